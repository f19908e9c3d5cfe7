"""gaip_blender.step_level: the small height steps between footsteps leave the root, a stair stays; offline
and online (the stream as it ends each stance's first frames), and the engine and the live stream alike."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import step_level as sl
from gaip_mocap.gaip_blender.root_motion import FOOT_JOINTS

from edited_card import translation_with
from test_stride_scale import SHIPPED, _walk

STANCE, SWAP = 40, 8   # frames of one foot's full contact, frames of the handover between stances


def sinking_walk(steps=8, step_m=-0.02, stair=None, swap=SWAP):
    """(trans, joints, contact, stance starts): the support alternates feet; each new stance's foot lands
    step_m lower than the one before (stair: that stance index lands `stair` m higher instead), and the
    root follows the planted foot, as the fusion does."""
    period = STANCE + swap
    frames = steps * period
    contact = np.zeros((frames, 2))
    trans = np.zeros((frames, 3))
    joints = np.zeros((frames, 24, 3))
    joints[:, list(FOOT_JOINTS), 1] = -0.9
    starts, height = [], 0.0
    for k in range(steps):
        s = k * period
        foot = k % 2
        contact[s:s + STANCE, foot] = 1.0
        contact[s + STANCE:s + period, foot] = np.linspace(0.85, 0.2, swap)
        contact[s + STANCE:s + period, 1 - foot] = np.linspace(0.3, 0.8, swap)
        if k:
            height += stair if stair is not None and k == steps // 2 else step_m
        trans[s:s + period, 1] = height
        trans[s:s + period, 2] = 0.01 * np.arange(s, s + period)
        starts.append(s)
    return trans, joints, contact, starts


def _stance_heights(trans, joints, contact):
    return [float(np.median(trans[a:b, 1] + joints[a:b, FOOT_JOINTS[f], 1])) for a, b, f in sl.stances(contact)]


def test_the_stances_are_the_full_contact_runs_of_one_foot():
    trans, joints, contact, starts = sinking_walk()
    found = sl.stances(contact)
    assert [a for a, _, _ in found] == starts
    assert all(b - a == STANCE and f == k % 2 for k, (a, b, f) in enumerate(found))


def _stances_by_frame(contact, high=0.9):
    """The definition, one frame at a time: runs of one supporting foot at full contact, MIN_FRAMES long."""
    out, run = [], None
    for t, (left, right) in enumerate(contact):
        foot = 1 if right > left else 0
        full = (right if foot else left) >= high
        if full and run is not None and run[2] == foot:
            run[1] = t + 1
            continue
        if run is not None and run[1] - run[0] >= sl.MIN_FRAMES:
            out.append(tuple(run))
        run = [t, t + 1, foot] if full else None
    if run is not None and run[1] - run[0] >= sl.MIN_FRAMES:
        out.append(tuple(run))
    return out


def test_the_stances_match_their_definition_on_random_contacts():
    rng = np.random.default_rng(3)
    for _ in range(50):
        contact = np.clip(np.repeat(rng.random((30, 2)), rng.integers(1, 8), axis=0) * 1.3, 0, 1)
        assert sl.stances(contact) == _stances_by_frame(contact)


def test_offline_the_footsteps_come_back_to_one_level_and_only_the_height_moves():
    trans, joints, contact, _ = sinking_walk()
    assert np.ptp(_stance_heights(trans, joints, contact)) > 0.1            # 14 cm sunk before
    out = sl.take_translation(trans, joints, contact, 1.0, 0.1)
    np.testing.assert_allclose(_stance_heights(out, joints, contact), -0.9, atol=1e-12)
    assert np.array_equal(out[:, [0, 2]], trans[:, [0, 2]])
    assert np.abs(np.diff(out[:, 1] - trans[:, 1])).max() <= 0.02 / (sl.RAMP + 1) + 1e-12   # ramped, no jump
    half = sl.take_translation(trans, joints, contact, 0.5, 0.1)
    np.testing.assert_allclose(np.diff(_stance_heights(half, joints, contact)), -0.01, atol=1e-12)
    assert np.array_equal(sl.take_translation(trans, joints, contact, 0.0, 0.1), trans)


def test_a_stance_that_follows_at_once_is_still_ramped_in():
    trans, joints, contact, _ = sinking_walk(swap=0)          # one foot's full contact straight after the other's
    assert all(b == a2 for (_, b, _), (a2, _, _) in zip(sl.stances(contact), sl.stances(contact)[1:]))
    out = sl.take_translation(trans, joints, contact, 1.0, 0.1)
    np.testing.assert_allclose(_stance_heights(out, joints, contact), -0.9, atol=0.02 / (sl.RAMP + 1) + 1e-12)
    assert np.abs(np.diff(out[:, 1] - trans[:, 1])).max() <= 0.02 / (sl.RAMP + 1) + 1e-12


def test_a_step_up_larger_than_max_step_is_kept():
    trans, joints, contact, _ = sinking_walk(step_m=0.0, stair=0.17)
    out = sl.take_translation(trans, joints, contact, 1.0, 0.1)
    np.testing.assert_array_equal(out, trans)
    leveled = sl.take_translation(trans, joints, contact, 1.0, 0.2)   # a max_step over the stair takes it out
    assert np.ptp(_stance_heights(leveled, joints, contact)) < 1e-12


def test_online_a_stance_is_leveled_once_known_and_the_ramp_follows():
    trans, joints, contact, starts = sinking_walk()
    out = sl.online_translation(trans, joints, contact, 1.0, 0.1)
    known = starts[1] + sl.MIN_FRAMES - 1                  # the second stance's third frame
    np.testing.assert_array_equal(out[:known], trans[:known])
    np.testing.assert_allclose(out[known + sl.RAMP - 1:starts[2], 1], 0.0, atol=1e-12)   # back on the first level
    late = [float(out[s + sl.MIN_FRAMES + sl.RAMP, 1]) for s in starts]
    np.testing.assert_allclose(late, 0.0, atol=1e-12)
    stream = sl.LevelStream(1.0, 0.1)
    live = np.array([stream.step(trans[t], joints[t], contact[t]) for t in range(len(trans))])
    stream.reset()
    again = np.array([stream.step(trans[t], joints[t], contact[t]) for t in range(len(trans))])
    np.testing.assert_array_equal(live, out)
    np.testing.assert_array_equal(again, out)


def test_the_engine_levels_offline_and_online_and_the_live_stream_as_the_online_solve():
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    from gaip_mocap.gaip_blender.root_motion import floor_height
    ori, acc = _walk()
    plain, leveled = Engine(SHIPPED, foot_lock=False), Engine(SHIPPED, foot_lock=False)
    for e in (plain, leveled):
        e.translation.root_sigma = 0.0
    plain.translation.level_strength = 0.0
    leveled.translation.level_strength, leveled.translation.level_max_step_m = 1.0, 0.1
    base, sol = plain.solve(ori, acc), leveled.solve(ori, acc)
    want = sl.take_translation(base.trans, root_relative_joints(base.pose), base.contact, 1.0, 0.1,
                               leveled.translation.high)
    assert np.abs(want - base.trans).max() > 0.005
    np.testing.assert_allclose(sol.trans, want, atol=1e-7)   # keyed joints in float32
    online = leveled.solve(ori, acc, mode="online").trans
    assert np.abs(online - plain.solve(ori, acc, mode="online").trans).max() > 0.005
    stream, live = leveled.stream(), []
    for t in range(len(ori)):
        if stream.push(ori[t], acc[t]) is not None:
            live.append(stream.last_trans)
    stream.flush()
    np.testing.assert_allclose(np.array(live + stream.flushed_trans), online, atol=1e-5)
    floored = leveled.solve(ori, acc, floor=True)
    assert (floored.trans[:, 1] >= floor_height(floored.joints) - 1e-6).all()


@pytest.mark.parametrize("key,value", [("level_strength", 1.5), ("level_strength", "full"), ("level_max_step_m", 0),
                                       ("level_max_step_m", 2.0), ("level_max_step_m", "tall")])
def test_a_bad_card_setting_is_refused(tmp_path, key, value):
    from gaip_mocap.gaip_blender.errors import ModelError
    from gaip_mocap.gaip_blender.translation import TranslationModel
    with pytest.raises(ModelError, match=key):
        TranslationModel(translation_with(tmp_path / "m", **{key: value}))
