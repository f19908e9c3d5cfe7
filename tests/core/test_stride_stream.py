"""gaip_blender.stride_stream: stride scaling from the cycles already known, frame by frame. Its stances are
stride_scale's, found as they end; a synthetic walk whose take under-travels is lengthened once a cycle is
over and not before; a whole take scales as the live stream does (the shipped pair, the walking fixture)."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import stride_scale as ss
from gaip_mocap.gaip_blender import stride_stream as sst

from edited_card import translation_with
from test_stride_scale import FPS, PERIOD, SHIPPED, _walk, synthetic_walk


def _stream_mids(prob):
    foot, out = sst._Foot(), []
    for t, p in enumerate(prob):
        mid = sst.StrideStream._stance(foot, float(p), t)
        if mid is not None:
            out.append((mid, t))
    return out


def test_stances_are_the_offline_ones_found_when_they_end():
    rng = np.random.default_rng(0)
    prob = np.clip(np.repeat(rng.random(40), 9) + rng.normal(0, 0.1, 360), 0, 1)
    found = _stream_mids(prob)
    offline = ss.mid_stances(prob)
    assert [m for m, _ in found] == offline[:len(found)] and len(found) >= len(offline) - 1   # the last may be open
    for mid, known in found:
        assert known > mid and prob[known - ss.STANCE_GAP:known + 1].max() <= ss.STANCE_ON   # up long enough


def test_the_stream_lengthens_an_under_travelling_walk_once_a_cycle_is_over(monkeypatch):
    # the synthetic cycle (1.25 s) outlasts the shipped horizon; with one that spans it, every frame after
    # the first known cycle has a recent one (the shipped horizon: the next test)
    monkeypatch.setattr(sst, "CAUSAL_HORIZON_S", 2.0)
    trans, joints, contact, ori, acc, true_z = synthetic_walk(frames=600)
    out = sst.online_translation(trans, joints, contact, ori, acc, FPS, 1.0)
    first_known = min(known for f in (0, 1) for _, known in _stream_mids(contact[:, f])[1:2])
    early = slice(1, first_known)
    assert np.allclose(np.diff(out[early, 2]), np.diff(trans[early, 2]))          # nothing known yet: as fused
    late = slice(first_known + PERIOD, len(trans) - 1)
    speed = np.diff(out[late, 2]).mean() / np.diff(true_z[late]).mean()
    assert abs(speed - 1.0) < 0.03                                                  # the true stride, 0.8 before
    assert np.array_equal(out[:, 1], trans[:, 1]) and np.abs(out[:, 0]).max() == 0
    assert np.array_equal(sst.online_translation(trans, joints, contact, ori, acc, FPS, 0.0), trans)


def test_frames_with_no_cycle_ended_within_the_horizon_keep_the_fused_steps():
    trans, joints, contact, ori, acc, true_z = synthetic_walk(frames=600)
    stream, legs = sst.StrideStream(FPS, 1.0), ss.LEG_SENSORS
    out, recent = [], []
    for t in range(len(trans)):
        out.append(stream.step(trans[t], joints[t], contact[t], ori[t, legs], acc[t, legs]))
        recent.append(bool(stream._cycles))          # what _factor kept for this frame
    step, fused, true = np.diff(np.array(out)[:, 2]), np.diff(trans[:, 2]), np.diff(true_z)
    recent = np.array(recent[1:])
    assert recent.any() and not recent[PERIOD:].all()   # the gaps between cycles are longer than the horizon
    np.testing.assert_allclose(step[~recent], fused[~recent])
    np.testing.assert_allclose(step[recent], true[recent], rtol=0.03)


def test_a_stream_reset_starts_again():
    trans, joints, contact, ori, acc, _ = synthetic_walk(frames=300)
    stream = sst.StrideStream(FPS, 1.0)
    legs = ss.LEG_SENSORS
    run = [stream.step(trans[t], joints[t], contact[t], ori[t, legs], acc[t, legs]) for t in range(len(trans))]
    stream.reset()
    again = [stream.step(trans[t], joints[t], contact[t], ori[t, legs], acc[t, legs]) for t in range(len(trans))]
    np.testing.assert_array_equal(np.array(run), np.array(again))


def test_the_live_stream_scales_as_the_online_solve():
    from gaip_mocap.gaip_blender.engine import Engine
    ori, acc = _walk()
    engine = Engine(SHIPPED)
    engine.translation.zupt_strength, engine.translation.zupt_online = 1.0, True
    engine.translation.zupt_gain = 1.1            # so that the walk's cycles do lengthen it
    whole = engine.solve(ori, acc, mode="online").trans
    stream, live = engine.stream(), []
    for t in range(len(ori)):
        if stream.push(ori[t], acc[t]) is not None:
            live.append(stream.last_trans)
    stream.flush()
    live = np.array(live + stream.flushed_trans)
    np.testing.assert_allclose(live, whole, atol=1e-5)
    engine.translation.zupt_online = False
    plain = engine.solve(ori, acc, mode="online").trans
    assert np.abs(whole - plain).max() > 0.02


@pytest.mark.parametrize("value", [1, "yes", None])
def test_a_bad_card_online_switch_is_refused(tmp_path, value):
    from gaip_mocap.gaip_blender.errors import ModelError
    from gaip_mocap.gaip_blender.translation import TranslationModel
    with pytest.raises(ModelError, match="zupt_online"):
        TranslationModel(translation_with(tmp_path / "m", zupt_online=value))


def test_a_cycle_known_late_but_ended_long_ago_is_not_used():
    stream = sst.StrideStream(FPS, 1.0)
    stream._cycles = [(100, 1.5), (10, 1.2)]     # the second foot's cycle became known after the first's
    t = 60 + int(stream.horizon)
    assert stream._factor(t) == 1.5 and stream._cycles == [(100, 1.5)]
    assert stream._factor(100 + int(stream.horizon) + 1) == 1.0
