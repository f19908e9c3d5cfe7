import numpy as np
import pytest

from gaip_mocap.gaip_blender import rotations as R


def random_rots(n, seed=0):
    rng = np.random.default_rng(seed)
    return R.quat_to_matrix(rng.normal(size=(n, 4)))


def test_quat_matrix_round_trip():
    m = random_rots(500)
    back = R.quat_to_matrix(R.matrix_to_quat(m))
    assert np.allclose(back, m, atol=1e-10)


def test_axis_angle_round_trip_and_180():
    rng = np.random.default_rng(1)
    aa = R.normalize(rng.normal(size=(200, 3))) * rng.uniform(0, np.pi - 1e-3, size=(200, 1))
    assert np.allclose(R.matrix_to_axis_angle(R.axis_angle_to_matrix(aa)), aa, atol=1e-8)
    for axis in np.eye(3):
        m = R.axis_angle_to_matrix(axis * np.pi)
        back = R.matrix_to_axis_angle(m)
        assert np.isclose(np.linalg.norm(back), np.pi)
        assert np.allclose(R.axis_angle_to_matrix(back), m, atol=1e-10)


def test_identity_everywhere():
    eye = np.eye(3)[None]
    assert np.allclose(R.matrix_to_quat(eye), [[1, 0, 0, 0]])
    assert np.allclose(R.matrix_to_axis_angle(eye), 0)
    assert np.allclose(R.axis_angle_to_matrix(np.zeros((1, 3))), eye)
    assert np.allclose(R.sixd_to_matrix(R.matrix_to_6d(eye)), eye)


def test_non_unit_quaternion_is_normalised():
    q = np.array([2.0, 0.0, 0.0, 2.0])
    m = R.quat_to_matrix(q)
    assert np.allclose(m @ m.T, np.eye(3))
    assert np.isclose(np.linalg.det(m), 1.0)


def test_6d_round_trip_and_non_orthogonal_input():
    m = random_rots(100, seed=2)
    assert np.allclose(R.sixd_to_matrix(R.matrix_to_6d(m)), m, atol=1e-10)
    d6 = R.matrix_to_6d(m) * 3.0 + 0.01
    out = R.sixd_to_matrix(d6)
    assert np.allclose(out @ np.swapaxes(out, -1, -2), np.eye(3), atol=1e-10)


def test_leading_axes_are_vectorised():
    m = random_rots(24, seed=3).reshape(2, 3, 4, 3, 3)
    assert R.matrix_to_quat(m).shape == (2, 3, 4, 4)
    assert R.matrix_to_axis_angle(m).shape == (2, 3, 4, 3)
    assert R.matrix_to_6d(m).shape == (2, 3, 4, 6)


def test_slerp_endpoints_midpoint_short_path():
    q0 = R.axis_angle_to_quat(np.array([0, 0, 0.0]))
    q1 = R.axis_angle_to_quat(np.array([0, 0, 1.0]))
    assert np.allclose(R.slerp(q0, q1, 0.0), q0)
    assert np.allclose(R.slerp(q0, q1, 1.0), q1)
    mid = R.slerp(q0, q1, 0.5)
    assert np.allclose(R.quat_to_axis_angle(mid), [0, 0, 0.5])
    # -q1 is the same rotation: slerp must take the short path
    assert np.allclose(R.quat_to_axis_angle(R.slerp(q0, -q1, 0.5)), [0, 0, 0.5])
    ts = np.linspace(0, 1, 5)
    out = R.slerp(np.broadcast_to(q0, (5, 4)), np.broadcast_to(q1, (5, 4)), ts)
    assert np.allclose(R.quat_to_axis_angle(out)[:, 2], ts)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)])
def test_geodesic_angle(axis):
    a = R.normalize(np.array(axis, float))
    base = random_rots(10, seed=4)
    rot = R.axis_angle_to_matrix(a * np.deg2rad(10))
    ang = R.geodesic_angle(base, base @ rot)
    assert np.allclose(np.rad2deg(ang), 10.0)
    assert np.allclose(R.geodesic_angle(base, base), 0.0, atol=1e-7)
    assert np.isclose(R.geodesic_angle(np.eye(3), R.axis_angle_to_matrix(a * np.pi)), np.pi)


def test_euler_matches_axis_products():
    ang = np.deg2rad([30.0, -40.0, 75.0])
    m = R.euler_to_matrix(ang, "ZXY")
    expect = (R.axis_angle_to_matrix([0, 0, ang[0]]) @ R.axis_angle_to_matrix([ang[1], 0, 0])
              @ R.axis_angle_to_matrix([0, ang[2], 0]))
    assert np.allclose(m, expect)


def test_orthonormalize():
    m = random_rots(20, seed=5) + 0.01
    o = R.orthonormalize(m)
    assert np.allclose(o @ np.swapaxes(o, -1, -2), np.eye(3), atol=1e-10)
    assert np.allclose(np.linalg.det(o), 1.0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_long_gram_schmidt_runs_on_coordinate_rows_with_the_same_result(dtype):
    rng = np.random.default_rng(3)
    a1 = rng.normal(size=(R.LONG // 8, 24, 3)).astype(dtype)     # 24 joints a frame: past LONG rows
    a2 = rng.normal(size=a1.shape).astype(dtype)
    whole = R.columns_to_rotation(a1, a2)
    parts = np.concatenate([R.columns_to_rotation(a1[i:i + 50], a2[i:i + 50]) for i in range(0, len(a1), 50)])
    assert a1.shape[0] * 24 >= R.LONG > 50 * 24 and whole.dtype == dtype
    assert np.abs(whole - parts).max() < (1e-5 if dtype == np.float32 else 1e-12)
    assert np.abs(np.swapaxes(whole, -1, -2) @ whole - np.eye(3)).max() < (1e-4 if dtype == np.float32 else 1e-12)
