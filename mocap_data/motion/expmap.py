"""Reader for the cmu-expmap CSV clips (117 values a line) with their skeleton.json.

The source's FK uses row vectors (p_child = offset @ R_parent + p_parent, R_child = R_local @ R_parent);
in column form the local rotation is R_local^T, i.e. the rotation by minus the exponential map.
Offsets are ASF units x 70 (skeleton.json 'about'); the root position is in plain ASF units, i.e. the
offsets divided by 70 (checked: standing root height = hip-joint drop + thigh + shin). ASF units are
1/0.45 inch as in the CMU ASF files.
"""
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
from .json_file import read_json
from .source import SourceMotion

NAMES = ("root", "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "ltoes_end",
         "rhipjoint", "rfemur", "rtibia", "rfoot", "rtoes", "rtoes_end",
         "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head", "head_end",
         "lclavicle", "lhumerus", "lradius", "lwrist", "lhand", "lfingers", "lfingers_end",
         "lthumb", "lthumb_end",
         "rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rfingers_end",
         "rthumb", "rthumb_end")
OFFSET_PER_ASF_UNIT = 70.0
ASF_UNIT_M = 0.0254 / 0.45
FPS = 120.0


def load_skeleton(path):
    path = Path(path)
    doc = read_json(path)
    try:
        parents = np.array(doc["parent"], dtype=int)
        offsets = np.array(doc["offset"], dtype=np.float64)
    except (KeyError, TypeError, ValueError, OverflowError):   # OverflowError: an infinite parent index
        raise InputError("skeleton.json needs 'parent' (list of ints) and 'offset' (list of xyz)",
                         path=path) from None
    if parents.shape != (len(NAMES),) or offsets.shape != (len(NAMES), 3):
        raise InputError(f"expected {len(NAMES)} joints in 'parent' and 'offset'", path=path)
    if not np.isfinite(offsets).all():
        raise InputError("'offset' holds a value that is not a finite number", path=path, field="offset")
    if parents[0] != -1 or any(not (0 <= p < j) for j, p in enumerate(parents[1:], 1)):
        raise InputError("'parent' must list parents before children, root first", path=path, field="parent")
    return parents, offsets


def find_skeleton(csv_path):
    p = Path(csv_path).resolve().parent
    for folder in [p, *p.parents][:4]:
        if (folder / "skeleton.json").exists():
            return folder / "skeleton.json"
    raise InputError("no skeleton.json in this folder or up to three folders above", path=csv_path)


def read_expmap(path, skeleton=None):
    path = Path(path)
    parents, offsets = load_skeleton(skeleton or find_skeleton(path))
    try:
        lines = path.read_text(encoding="latin-1").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    rows = [(n, ln) for n, ln in enumerate(lines, 1) if ln.strip()]
    if not rows:
        raise InputError("no frames", path=path)
    n_val = 3 + 3 * len(NAMES)
    try:
        data = np.array([ln.split(",") for _, ln in rows], dtype=np.float64)
        ok = data.ndim == 2 and data.shape[1] == n_val and np.isfinite(data).all()
    except ValueError:
        ok = False
    if not ok:
        for f, (n, ln) in enumerate(rows):
            parts = ln.split(",")
            if len(parts) != n_val:
                raise InputError(f"expected {n_val} comma-separated values, found {len(parts)}",
                                 path=path, line=n, frame=f)
            try:
                v = np.array(parts, dtype=np.float64)
            except ValueError:
                raise InputError("non-numeric value", path=path, line=n, frame=f) from None
            if not np.isfinite(v).all():
                raise InputError("non-finite value", path=path, line=n, frame=f)
    T = data.shape[0]
    root = data[:, :3] * OFFSET_PER_ASF_UNIT + offsets[0]
    local = axis_angle_to_matrix(-data[:, 3:].reshape(T, len(NAMES), 3))
    return SourceMotion(path=str(path), names=list(NAMES), parents=parents, offsets=offsets,
                        local_rots=local, root_pos=root, fps=FPS,
                        units_to_m=ASF_UNIT_M / OFFSET_PER_ASF_UNIT, fmt="expmap")
