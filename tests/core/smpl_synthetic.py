"""A small SYNTHETIC model file with SMPL's layout (no SMPL data): for tests of the SMPL body loader,
skinning and the Blender body. `synthetic_smpl_arrays(seed)` -> dict of arrays; the J_regressor
averages four vertices placed symmetrically around each rest joint, so the template's joints are
SMPL's neutral rest joints exactly; every vertex is skinned to its joint and that joint's parent."""
import pickle

import numpy as np

from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints


def synthetic_smpl_arrays(seed=0, extra_per_joint=12, num_betas=10):
    rng = np.random.default_rng(seed)
    joints = rest_joints()
    verts, owner, jr_rows = [], [], []
    for j in range(24):
        base = len(verts)
        for d in (np.array([0.02, 0, 0]), np.array([-0.02, 0, 0]), np.array([0, 0.02, 0.01]),
                  np.array([0, -0.02, -0.01])):
            verts.append(joints[j] + d)
            owner.append(j)
        jr_rows.append(range(base, base + 4))
        p = max(PARENTS[j], 0)
        for _ in range(extra_per_joint):  # skin points between the joint and its parent
            t = rng.uniform(0, 1)
            verts.append(joints[p] + t * (joints[j] - joints[p]) + rng.normal(scale=0.03, size=3))
            owner.append(j)
    v = np.array(verts)
    num = len(v)
    jr = np.zeros((24, num))
    for j, rows in enumerate(jr_rows):
        jr[j, list(rows)] = 0.25
    w = np.zeros((num, 24))
    for i, j in enumerate(owner):
        share = rng.uniform(0.5, 1.0)
        w[i, j] += share
        w[i, max(PARENTS[j], 0)] += 1.0 - share
    kintree = np.array([[2 ** 32 - 1] + list(PARENTS[1:]), list(range(24))], dtype=np.int64)
    faces = np.array([(i, i + 1, i + 2) for i in range(0, num - 2, 3)], dtype=np.int64)
    return {"v_template": v, "shapedirs": rng.normal(scale=0.01, size=(num, 3, num_betas)),
            "posedirs": rng.normal(scale=0.002, size=(num, 3, 207)), "J_regressor": jr, "weights": w,
            "kintree_table": kintree, "f": faces}


def write_npz(path, arrays):
    np.savez(path, **arrays)
    return path


def write_pkl(path, arrays):
    path.write_bytes(pickle.dumps(arrays, protocol=2))
    return path
