import numpy as np

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.gaip_blender import skeleton as S
from gaip_mocap.gaip_blender.fk import forward_kinematics, global_to_local


def test_topology_sets():
    assert len(S.JOINT_NAMES) == 24 and len(S.PARENTS) == 24
    assert all(S.PARENTS[j] < j for j in range(1, 24))
    assert set(S.REDUCED_JOINTS).isdisjoint(S.IGNORED_JOINTS)
    assert sorted(set(S.REDUCED_JOINTS) | set(S.IGNORED_JOINTS)) == list(range(24))
    assert S.IMU_JOINTS == (18, 19, 4, 5, 15, 0)
    for names in S.NAMING_SCHEMES.values():
        assert len(set(names)) == 24


def test_mirror_perm_swaps_sides():
    for j, name in enumerate(S.JOINT_NAMES):
        m = S.JOINT_NAMES[S.MIRROR_PERM[j]]
        assert m == name.replace("left", "#").replace("right", "left").replace("#", "right")
    rest = S.rest_joints()
    # left joints are at +x
    left = [j for j, n in enumerate(S.JOINT_NAMES) if n.startswith("left")]
    assert (rest[left, 0] > 0).all()


def test_fk_rest_and_rigid_root():
    T = 7
    local = np.broadcast_to(np.eye(3), (T, 24, 3, 3)).copy()
    _, pos = forward_kinematics(local)
    assert np.allclose(pos, S.rest_joints())
    rng = np.random.default_rng(0)
    root = R.axis_angle_to_matrix(rng.normal(size=(T, 3)))
    local[:, 0] = root
    trans = rng.normal(size=(T, 3))
    glob, pos = forward_kinematics(local, trans)
    pelvis = S.REST_OFFSETS[0] + trans
    expect = pelvis[:, None] + np.einsum("tij,nj->tni", root, S.rest_joints() - S.REST_OFFSETS[0])
    assert np.allclose(pos, expect)
    assert np.allclose(glob, root[:, None])


def test_fk_bone_lengths_and_global_local_round_trip():
    rng = np.random.default_rng(1)
    local = R.axis_angle_to_matrix(rng.normal(size=(5, 24, 3)))
    glob, pos = forward_kinematics(local)
    for j in range(1, 24):
        d = np.linalg.norm(pos[:, j] - pos[:, S.PARENTS[j]], axis=-1)
        assert np.allclose(d, np.linalg.norm(S.REST_OFFSETS[j]))
    assert np.allclose(global_to_local(glob), local)


def test_detect_scheme():
    for key, names in S.NAMING_SCHEMES.items():
        assert S.detect_scheme(list(names) + ["root"]) == key
    assert S.detect_scheme(["Hips", "Spine"]) is None
