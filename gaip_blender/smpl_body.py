"""The real SMPL body from a model file the user obtained themselves (the project ships no SMPL data).

    body = load_smpl_body("SMPL_NEUTRAL.npz")            # or a .pkl of plain numpy arrays
    verts, joints = shaped(body, betas)                   # (V,3), (24,3) in the SMPL frame, metres

Files: `.npz` (read with allow_pickle=False) or `.pkl` read through the restricted unpickler of
gaip_blender.importers.dip_pkl (numpy arrays and plain containers only: nothing in the file can run).
The original SMPL `.pkl` files hold chumpy objects and a scipy sparse J_regressor; those are refused
with advice to convert the file to `.npz` of plain arrays first. Keys: v_template (V,3), shapedirs
(V,3,B) (optional: no shape then), J_regressor (24,V), weights (V,24), kintree_table (2,24), f (F,3),
posedirs (V,3,207) (optional; used by the mesh metric, not by Blender's Armature modifier).

Shape: v = v_template + shapedirs[..., :len(betas)] @ betas, rest joints = J_regressor @ v.
"""
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .skeleton import NUM_JOINTS, PARENTS

NUM_BETAS = 10  # what the Blender operator offers; files may carry more shape components


@dataclass
class SmplBody:
    v_template: np.ndarray  # (V,3)
    shapedirs: object  # (V,3,B) or None
    posedirs: object  # (V,3,207) or None
    J_regressor: np.ndarray  # (24,V)
    weights: np.ndarray  # (V,24)
    faces: np.ndarray  # (F,3) int
    path: str = ""

    @property
    def num_betas(self):
        return 0 if self.shapedirs is None else self.shapedirs.shape[2]


def read_model_arrays(path):
    """{key: array} of an SMPL model file (.npz or restricted .pkl); InputError for anything else."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise InputError("SMPL model file not found", path=path)
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"cannot read the SMPL model ({exc})", path=path) from None
    if suffix == ".pkl":
        from .importers.dip_pkl import safe_load
        try:
            data = safe_load(path)
        except InputError as exc:
            reason = str(exc).removeprefix(f"{path}: ")
            raise InputError(f"only .npz SMPL model files, or .pkl files of plain numpy arrays, are read "
                             f"({reason}). Original SMPL .pkl files hold chumpy objects and a sparse "
                             "J_regressor: convert the file to .npz of plain arrays (v_template, shapedirs, "
                             "J_regressor, weights, kintree_table, f) first", path=path) from None
        if not isinstance(data, dict):
            raise InputError(f"expected a dict of arrays, found {type(data).__name__}", path=path)
        return {str(k): v for k, v in data.items()}
    raise InputError(f"SMPL model files are .npz or .pkl, not {suffix or 'a file without extension'}", path=path)


def _array(arrays, key, path, shape, kind="f"):
    """arrays[key] as a numeric array whose shape matches `shape` (None = any length)."""
    if key not in arrays:
        raise InputError("SMPL model lacks a key", path=path, field=key)
    a = arrays[key]
    if not isinstance(a, np.ndarray) or a.dtype.kind not in ("iu" if kind == "i" else "fiu"):
        raise InputError(f"expected a numeric array, found {type(a).__name__}", path=path, field=key)
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"has shape {a.shape}, expected {want}", path=path, field=key)
    if kind == "f" and not np.all(np.isfinite(a)):
        raise InputError("holds NaN or infinite values", path=path, field=key)
    return a


def check_kintree(arrays, path):
    if "kintree_table" in arrays:
        table = _array(arrays, "kintree_table", path, (2, NUM_JOINTS), kind="i")
        parents = table[0].astype(np.int64)
        parents[0] = -1  # SMPL stores 2**32 - 1 there
        if not np.array_equal(parents, PARENTS) or not np.array_equal(table[1], np.arange(NUM_JOINTS)):
            raise InputError("the model's joint tree is not SMPL's 24-joint tree", path=path, field="kintree_table")


def load_smpl_body(path):
    """An SmplBody from the user's model file, every array checked (InputError names the key)."""
    path = Path(path)
    arrays = read_model_arrays(path)
    v = _array(arrays, "v_template", path, (None, 3)).astype(np.float64)
    num = len(v)
    if num < 4:
        raise InputError(f"only {num} vertices", path=path, field="v_template")
    jr = _array(arrays, "J_regressor", path, (NUM_JOINTS, num)).astype(np.float64)
    w = _array(arrays, "weights", path, (num, NUM_JOINTS)).astype(np.float64)
    if np.any(w < 0) or np.any(w.sum(1) <= 0):
        raise InputError("skinning weights must be >= 0 with a positive sum per vertex", path=path, field="weights")
    faces = _array(arrays, "f", path, (None, 3), kind="i").astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= num):
        raise InputError(f"face indices must lie in 0..{num - 1}", path=path, field="f")
    shapedirs = None
    if "shapedirs" in arrays:
        shapedirs = _array(arrays, "shapedirs", path, (num, 3, None)).astype(np.float64)
    posedirs = None
    if "posedirs" in arrays:
        posedirs = _array(arrays, "posedirs", path, (num, 3, 207)).astype(np.float64)
    check_kintree(arrays, path)
    return SmplBody(v, shapedirs, posedirs, jr, w, faces, str(path))


def shaped(body, betas=None):
    """(vertices (V,3), rest joints (24,3)) of the body with shape parameters betas (B,) (None: template)."""
    v = body.v_template
    betas = np.zeros(0) if betas is None else np.asarray(betas, dtype=np.float64).ravel()
    if betas.size and np.any(betas != 0):
        if betas.size > body.num_betas:
            raise InputError(f"{betas.size} shape parameters given, the model has {body.num_betas}",
                             path=body.path, field="shapedirs")
        v = v + body.shapedirs[:, :, :betas.size] @ betas
    return v, body.J_regressor @ v
