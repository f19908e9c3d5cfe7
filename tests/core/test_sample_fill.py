"""The invalid-sample rule: the whole-take check (written out over the 9 entries) decides exactly like
the one-frame check the live path uses, in float32 and float64, and the hold copies the right samples."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
from gaip_mocap.gaip_blender.sample_fill import ACC_LIMIT, fill_invalid, invalid_mask


def defective_take(num=400, seed=0):
    rng = np.random.default_rng(seed)
    ori = axis_angle_to_matrix(rng.normal(size=(num, 6, 3)))
    acc = rng.normal(scale=20.0, size=(num, 6, 3))
    cells = rng.choice(num * 6, size=60, replace=False)
    for k, c in enumerate(cells):
        t, s = divmod(int(c), 6)
        kind = k % 6
        if kind == 0:
            ori[t, s, rng.integers(3), rng.integers(3)] = np.nan
        elif kind == 1:
            acc[t, s, rng.integers(3)] = np.inf
        elif kind == 2:
            ori[t, s] = -ori[t, s]                           # a reflection: det -1
        elif kind == 3:
            ori[t, s, 0, 0] += rng.choice([-1, 1]) * rng.uniform(0.03, 0.3)   # either side of ROT_TOL
        elif kind == 4:
            acc[t, s] *= ACC_LIMIT * rng.uniform(0.9, 1.1) / np.linalg.norm(acc[t, s])  # either side
        else:
            ori[t, s] *= rng.uniform(0.97, 1.03)             # scaled, maybe within tolerance
    return ori, acc


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_take_check_equals_the_frame_by_frame_check(dtype):
    ori, acc = defective_take()
    ori, acc = ori.astype(dtype), acc.astype(dtype)
    whole = invalid_mask(ori, acc)
    frames = np.array([invalid_mask(ori[t], acc[t]) for t in range(len(ori))])
    assert whole.shape == (len(ori), 6)
    assert 30 < whole.sum() <= 60                             # most defects count, a few are in tolerance
    assert (whole == frames).all()


def test_hold_copies_the_last_valid_sample_and_keeps_the_rest_untouched():
    ori, acc = defective_take(seed=1)
    ori[:3, 2] = np.nan                                       # before the first valid: take the first valid
    res = fill_invalid(ori, acc, dtype=np.float32)
    bad = invalid_mask(ori, acc)
    assert res.ori.dtype == np.float32 and (res.filled == bad).all()
    for t, s in zip(*np.nonzero(bad)):
        good = [u for u in range(t, -1, -1) if not bad[u, s]] or [u for u in range(len(ori)) if not bad[u, s]]
        assert np.array_equal(res.ori[t, s], ori[good[0], s].astype(np.float32))
        assert np.array_equal(res.acc[t, s], acc[good[0], s].astype(np.float32))
    keep = ~bad
    assert np.array_equal(res.ori[keep], ori[keep].astype(np.float32))
    assert np.array_equal(res.acc[keep], acc[keep].astype(np.float32))


def test_the_live_holder_feeds_what_the_take_fill_does_once_every_sensor_was_seen():
    from gaip_mocap.gaip_blender.sample_fill import SampleHolder
    ori, acc = defective_take(num=200, seed=2)
    ori, acc = ori.astype(np.float32), acc.astype(np.float32)
    res = fill_invalid(ori, acc, dtype=np.float32)
    bad = invalid_mask(ori, acc)
    ready = int(np.max(np.argmax(~bad, axis=0)))              # the frame every sensor has been valid by
    holder = SampleHolder()
    clean = 0
    for t in range(len(ori)):
        o, a = holder.apply(ori[t], acc[t])
        assert (holder.filled == bad[t]).all()
        if t >= ready:
            assert holder.ready
            np.testing.assert_array_equal(o, res.ori[t])
            np.testing.assert_array_equal(a, res.acc[t])
        clean += not bad[t].any()
    assert 0 < clean < len(ori)                                 # both the plain copy and the hold were used
