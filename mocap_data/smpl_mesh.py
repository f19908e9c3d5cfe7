"""SMPL mesh from a user's own model file, for the mesh error metric only (the project ships no model).

Reads the `.npz` form of an SMPL model (keys v_template (V,3), weights (V,24), J_regressor (24,V),
kintree_table (2,24), optional posedirs (V,3,207)); loaded with allow_pickle=False, so nothing in
the file can run. Shape is the template (betas = 0). The original `.pkl` files hold chumpy objects
and are refused with a message: convert them to .npz first (e.g. with numpy, from a Python that has
chumpy). Skinning is standard linear blend skinning with pose blend shapes.
"""
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.skeleton import PARENTS


@dataclass
class SmplModel:
    v_template: np.ndarray  # (V,3)
    weights: np.ndarray  # (V,24)
    joints: np.ndarray  # (24,3) rest joints = J_regressor @ v_template
    posedirs: object  # (V,3,207) or None
    path: str = ""


def load_smpl_model(path):
    path = Path(path)
    if path.suffix.lower() == ".pkl":  # plain-array pickles, through the restricted loader (smpl_body)
        from gaip_mocap.gaip_blender.smpl_body import load_smpl_body
        return smpl_model(load_smpl_body(path))
    if path.suffix.lower() != ".npz":
        raise InputError("only .npz SMPL model files are read (the .pkl ones need chumpy); convert it to .npz "
                         "with keys v_template, weights, J_regressor, kintree_table, posedirs", path=path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"cannot read the SMPL model ({exc})", path=path) from None
    for key in ("v_template", "weights", "J_regressor"):
        if key not in arrays:
            raise InputError("SMPL model lacks a key", path=path, field=key)
    v = np.asarray(arrays["v_template"], np.float64)
    w = np.asarray(arrays["weights"], np.float64)
    jr = np.asarray(arrays["J_regressor"], np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or w.shape != (len(v), 24) or jr.shape != (24, len(v)):
        raise InputError(f"unexpected shapes v_template {v.shape}, weights {w.shape}, J_regressor {jr.shape}",
                         path=path)
    if "kintree_table" in arrays:
        parents = np.asarray(arrays["kintree_table"])[0].astype(np.int64)
        parents[0] = -1
        if not np.array_equal(parents, PARENTS):
            raise InputError("the model's joint tree is not SMPL's 24-joint tree", path=path, field="kintree_table")
    posedirs = arrays.get("posedirs")
    if posedirs is not None:
        posedirs = np.asarray(posedirs, np.float64)
        if posedirs.shape != (len(v), 3, 207):
            raise InputError(f"posedirs has shape {posedirs.shape}, expected ({len(v)}, 3, 207)",
                             path=path, field="posedirs")
    return SmplModel(v, w, jr @ v, posedirs, str(path))


def skin(model, local_rots):
    """Vertices (T,V,3) and joints (T,24,3) of local rotations (T,24,3,3), root at the model's rest root."""
    local_rots = np.asarray(local_rots, np.float64)
    num = local_rots.shape[0]
    rest = model.joints
    verts = np.broadcast_to(model.v_template, (num,) + model.v_template.shape)
    if model.posedirs is not None:
        feat = (local_rots[:, 1:] - np.eye(3)).reshape(num, 207)
        verts = verts + np.einsum("vcp,tp->tvc", model.posedirs, feat)
    glob = np.empty_like(local_rots)
    pos = np.empty((num, 24, 3))
    for j, p in enumerate(PARENTS):
        if p < 0:
            glob[:, j], pos[:, j] = local_rots[:, j], rest[j]
        else:
            glob[:, j] = glob[:, p] @ local_rots[:, j]
            pos[:, j] = pos[:, p] + np.einsum("tij,j->ti", glob[:, p], rest[j] - rest[p])
    # each joint's transform relative to the rest pose: x -> G_j (x - J_j) + p_j
    trans = pos - np.einsum("tjik,jk->tji", glob, rest)
    blend_r = np.einsum("vj,tjik->tvik", model.weights, glob)
    blend_t = np.einsum("vj,tji->tvi", model.weights, trans)
    return np.einsum("tvik,tvk->tvi", blend_r, verts) + blend_t, pos


def smpl_model(body, betas=None, pose_blend_shapes=True):
    """A runtime SmplBody (gaip_blender.smpl_body) as an SmplModel (skinning, mesh metric) with that shape."""
    from gaip_mocap.gaip_blender.smpl_body import shaped
    v, joints = shaped(body, betas)
    return SmplModel(v, body.weights, joints, body.posedirs if pose_blend_shapes else None, body.path)
