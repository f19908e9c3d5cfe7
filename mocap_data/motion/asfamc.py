"""ASF/AMC reader (Acclaim; CMU, HDM05, VICON). Files are read as latin-1 (AMC comments hold
non-UTF-8 bytes).

Each bone becomes a joint placed at the bone's start; its rotation moves its own segment. With the
bone's rest frame C (from `axis`) and the AMC angles E (applied in the `axis` order, extrinsic),
the global frame is G = G_parent C E C^-1, so the zero-channel rest has every G = identity and bone
directions as the ASF gives them. Lengths: `:units length L` means file units of 1/L inch (CMU
convention), so metres = value / L * 0.0254.
"""
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import euler_to_matrix
from .source import SourceMotion


def _read_lines(path):
    try:
        return Path(path).read_text(encoding="latin-1").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None


def _floats(parts, path, lineno, n=None):
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"expected numbers, found {' '.join(parts)[:60]!r}", path=path, line=lineno) from None
    if n is not None and len(vals) != n:
        raise InputError(f"expected {n} numbers, found {len(vals)}", path=path, line=lineno)
    if not np.all(np.isfinite(vals)):
        raise InputError("non-finite number", path=path, line=lineno)
    return vals


# keys that must be followed by a value, per section (a bare key is an InputError, found by fuzzing)
_NEEDS_VALUE = {"units": ("length", "angle"), "root": ("axis",), "bonedata": ("name",)}
_ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")
_BONE_DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")


def _axis_order(text, path, lineno):
    order = text.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise InputError(f"axis order must be a permutation of XYZ, not {text!r}", path=path, line=lineno)
    return order


def _extrinsic(angles_deg, order):
    """Extrinsic rotation in `order` (e.g. 'XYZ': first X, then Y, then Z about fixed axes)."""
    order = order.upper()
    return euler_to_matrix(np.deg2rad(np.asarray(angles_deg)[..., ::-1]), order[::-1])


def read_asf(path):
    """Returns dict with bones {name: {...}}, root {...}, hierarchy {parent: [children]}, unit."""
    lines = _read_lines(path)
    bones, root, hierarchy = {}, {"order": ["TX", "TY", "TZ", "RX", "RY", "RZ"], "axis": "XYZ",
                                  "position": [0, 0, 0], "orientation": [0, 0, 0]}, {}
    length_unit, angle_deg = 1.0, True
    section, cur = None, None
    for lineno, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if line.startswith(":"):
            section = parts[0][1:].lower()
            continue
        key = parts[0].lower()
        if len(parts) < 2 and key in _NEEDS_VALUE.get(section, ()):
            raise InputError(f"{parts[0]!r} needs a value", path=path, line=lineno)
        if section == "units":
            if key == "length":
                length_unit = _floats(parts[1:2], path, lineno, 1)[0]
                if length_unit <= 0:
                    raise InputError("units length must be positive", path=path, line=lineno)
            elif key == "angle":
                angle_deg = parts[1].lower().startswith("deg")
        elif section == "root":
            if key == "order":
                root["order"] = [p.upper() for p in parts[1:]]
                if any(o not in _ROOT_CHANNELS for o in root["order"]):
                    raise InputError(f"root order must use {' '.join(_ROOT_CHANNELS)}", path=path, line=lineno)
            elif key == "axis":
                root["axis"] = _axis_order(parts[1], path, lineno)
            elif key in ("position", "orientation"):
                root[key] = _floats(parts[1:4], path, lineno, 3)
        elif section == "bonedata":
            if key == "begin":
                cur = {"dof": [], "axis": [0, 0, 0], "axis_order": "XYZ", "line": lineno}
            elif key == "end":
                if cur is None or "name" not in cur or "direction" not in cur or "length" not in cur:
                    raise InputError("bone lacks name, direction or length", path=path, line=lineno)
                bones[cur["name"]] = cur
                cur = None
            elif cur is None:
                continue
            elif key == "name":
                cur["name"] = parts[1]
            elif key == "direction":
                cur["direction"] = _floats(parts[1:4], path, lineno, 3)
            elif key == "length":
                cur["length"] = _floats(parts[1:2], path, lineno, 1)[0]
            elif key == "axis":
                cur["axis"] = _floats(parts[1:4], path, lineno, 3)
                cur["axis_order"] = _axis_order(parts[4], path, lineno) if len(parts) > 4 else "XYZ"
            elif key == "dof":
                cur["dof"] = [p.lower() for p in parts[1:]]
                if any(d not in _BONE_DOFS for d in cur["dof"]):
                    raise InputError(f"dof must use {' '.join(_BONE_DOFS)}", path=path, line=lineno)
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            hierarchy.setdefault(parts[0], []).extend(parts[1:])
    if not bones:
        raise InputError("no :bonedata (not an ASF file?)", path=path)
    if not angle_deg:
        raise InputError("only ':units angle deg' is supported", path=path)
    return {"bones": bones, "root": root, "hierarchy": hierarchy, "units_to_m": 0.0254 / length_unit,
            "path": str(path)}


def _skeleton(asf):
    """Joint list (root first, then bones depth-first) with parents and rest offsets."""
    names, parents, offsets, bone_of = ["root"], [-1], [np.zeros(3)], {"root": None}
    stack = [("root", 0)]
    seen = {"root"}
    while stack:
        name, j = stack.pop(0)
        for child in asf["hierarchy"].get(name, []):
            if child not in asf["bones"]:
                raise InputError(f"hierarchy names unknown bone {child!r}", path=asf["path"])
            if child in seen:
                raise InputError(f"bone {child!r} appears twice in the hierarchy", path=asf["path"])
            seen.add(child)
            if name == "root":
                off = np.zeros(3)
            else:
                b = asf["bones"][name]
                off = np.asarray(b["direction"]) * b["length"]
            names.append(child)
            parents.append(j)
            offsets.append(off)
            stack.insert(0, (child, len(names) - 1))
    # end sites: the tips of leaf bones
    for j, name in enumerate(list(names)):
        if name != "root" and not asf["hierarchy"].get(name):
            b = asf["bones"][name]
            names.append(f"{name}_end")
            parents.append(j)
            offsets.append(np.asarray(b["direction"]) * b["length"])
    return names, np.array(parents), np.array(offsets)


def read_amc(path, asf):
    """AMC motion on an ASF skeleton (dict from read_asf) -> SourceMotion (ASF units)."""
    lines = _read_lines(path)
    names, parents, offsets = _skeleton(asf)
    J = len(names)
    jindex = {n: i for i, n in enumerate(names)}
    frames, cur = [], None
    for lineno, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith(":"):
            continue
        parts = line.split()
        if len(parts) == 1 and parts[0].isdigit():
            cur = {}
            frames.append(cur)
            continue
        if cur is None:
            raise InputError(f"data before the first frame number: {line[:40]!r}", path=path, line=lineno)
        cur[parts[0]] = (_floats(parts[1:], path, lineno), lineno)
    if not frames:
        raise InputError("no frames", path=path)
    T = len(frames)
    local = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    root_pos = np.zeros((T, 3))
    # root
    order = asf["root"]["order"]
    rot_axes = [o[1] for o in order if o.startswith("R")]
    vals = np.zeros((T, len(order)))
    for f, fr in enumerate(frames):
        if "root" not in fr:
            raise InputError("frame has no root line", path=path, frame=f + 1)
        v, ln = fr["root"]
        if len(v) != len(order):
            raise InputError(f"root needs {len(order)} values, found {len(v)}", path=path, line=ln, frame=f + 1)
        vals[f] = v
    for k, o in enumerate(order):
        if o.startswith("T"):
            root_pos[:, "XYZ".index(o[1])] = vals[:, k]
    ang = np.zeros((T, 3))
    for k, o in enumerate(order):
        if o.startswith("R"):
            ang[:, "XYZ".index(o[1])] = vals[:, k]
    c = _extrinsic(np.asarray(asf["root"]["orientation"]), asf["root"]["axis"])
    # angles in the axis order given by `axis` (extrinsic), values keyed by X/Y/Z
    ax_order = asf["root"]["axis"]
    e = _extrinsic(ang[:, ["XYZ".index(a) for a in ax_order]], ax_order)
    local[:, 0] = c @ e @ c.T
    # bones
    g_rest = {}
    for j in range(1, J):
        name = names[j]
        if name.endswith("_end") and name not in asf["bones"]:
            continue
        b = asf["bones"][name]
        dof = b["dof"]
        cb = _extrinsic(np.asarray(b["axis"]), b["axis_order"])
        g_rest[j] = cb
        if not dof:
            continue
        ang = np.zeros((T, 3))
        for f, fr in enumerate(frames):
            if name not in fr:
                continue  # bones absent from a frame keep zero angles
            v, ln = fr[name]
            if len(v) != len(dof):
                raise InputError(f"bone {name!r} needs {len(dof)} values, found {len(v)}", path=path,
                                 line=ln, frame=f + 1)
            for d, x in zip(dof, v):
                if d in ("rx", "ry", "rz"):
                    ang[f, "xyz".index(d[1])] = x
        order = b["axis_order"]
        e = _extrinsic(ang[:, ["XYZ".index(a) for a in order]], order)
        local[:, j] = cb @ e @ cb.T
    return SourceMotion(path=str(path), names=names, parents=parents, offsets=offsets, local_rots=local,
                        root_pos=root_pos, fps=120.0, units_to_m=asf["units_to_m"], fmt="amc")


def find_asf(amc_path):
    """The ASF for an AMC: same stem prefix (HDM_bd_xxx.amc -> HDM_bd.asf), else the folder's only ASF."""
    amc_path = Path(amc_path)
    asfs = sorted(amc_path.parent.glob("*.asf")) + sorted(amc_path.parent.glob("*.ASF"))
    for a in asfs:
        if amc_path.stem.startswith(a.stem + "_") or amc_path.stem == a.stem:
            return a
    if len(asfs) == 1:
        return asfs[0]
    raise InputError("cannot find the ASF skeleton for this AMC (expected <subject>.asf beside it)",
                     path=amc_path)
