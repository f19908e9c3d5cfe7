"""Root translation metrics and ground truth (mocap_data.translation_metrics, mocap_data.root_truth)."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS, rest_joints
from gaip_mocap.mocap_data import root_truth as RT
from gaip_mocap.mocap_data import translation_metrics as TM

FPS = 60.0


def walk(frames=900, speed=1.2, step=0.5):
    """World joints of a straight walk along +z at `speed`: each foot stands still in the world for
    `step` seconds (stance), then is carried 6 cm up with the root for `step` seconds (swing)."""
    t = np.arange(frames) / FPS
    rel = np.repeat((rest_joints() - rest_joints()[0])[None], frames, axis=0)
    root = np.zeros((frames, 3))
    root[:, 1] = REST_OFFSETS[0][1]
    root[:, 2] = speed * t
    for k, foot in enumerate((10, 11)):
        cycle = np.floor((t / step + k) / 2.0)           # which stride this foot is in
        stance = (t / step + k) % 2.0 < 1.0
        planted = ((2 * cycle + 1) - k) * step * speed     # where it stands during this stride's stance
        rel[:, foot, 2] = np.where(stance, planted - root[:, 2], 0.0)
        rel[:, foot, 1] += np.where(stance, 0.0, 0.06)
    return root[:, None] + rel


def test_contacts_find_the_stance_foot():
    joints = walk()
    contact = RT.foot_contacts(joints, FPS)
    assert 0.3 < contact.mean() < 0.7
    speed = RT.foot_speed(joints, FPS)
    assert (speed[contact] < RT.CONTACT_SPEED).all()
    lifted = joints[:, [10, 11], 1] - RT.local_floor(joints, FPS)[:, None] > RT.CONTACT_HEIGHT
    assert not (contact & lifted).any()


def test_a_perfect_estimate_scores_zero_and_in_place_drifts_fully():
    joints = walk()
    rel = joints - joints[:, :1]
    trans = joints[:, 0] - REST_OFFSETS[0]
    perfect = TM.sequence_metrics(trans, rel, joints, FPS)
    assert perfect["root_err_cm"] == pytest.approx(0, abs=1e-9)
    assert perfect["drift_pct"] == pytest.approx(0, abs=1e-9)
    assert perfect["foot_skate_cm_s"] == pytest.approx(0, abs=1e-9)
    base = TM.with_baselines(trans, rel, np.zeros((len(joints), 6, 3)), joints, FPS)
    assert base["inplace"]["drift_pct"] == pytest.approx(100.0, rel=0.01)   # ended where it started
    assert base["inplace"]["root_err_cm"] == pytest.approx(100 * 1.2 * (599 / FPS) / 2, rel=0.02)
    assert base["inplace"]["foot_skate_cm_s"] > 50                          # feet slide back at ~walk speed


def test_drift_is_the_end_error_over_the_distance():
    joints = walk(600)
    rel = joints - joints[:, :1]
    true = joints[:, 0] - REST_OFFSETS[0]
    slow = true.copy()
    slow[:, 2] = true[0, 2] + 0.9 * (true[:, 2] - true[0, 2])    # 10 % short
    m = TM.sequence_metrics(slow, rel, joints, FPS)
    assert m["drift_pct"] == pytest.approx(10.0, rel=0.02)


def test_windows_of_ten_seconds_every_second_and_short_clips_are_one_window():
    starts, length = TM.window_starts(900, FPS)
    assert length == 600 and list(starts) == [0, 60, 120, 180, 240, 300]
    starts, length = TM.window_starts(150, FPS)
    assert length == 150 and list(starts) == [0]


def test_standing_still_has_no_drift_figure_and_aggregate_skips_it():
    joints = np.repeat(rest_joints()[None], 300, axis=0)
    m = TM.sequence_metrics(np.zeros((300, 3)), joints - joints[:, :1], joints, FPS)
    assert m["drift_pct"] is None and m["root_err_cm"] == pytest.approx(0, abs=1e-9)
    agg = TM.aggregate([m, {"root_err_cm": 2.0, "drift_pct": 4.0, "foot_skate_cm_s": 1.0}])
    assert agg["drift_pct"] == {"mean": 4.0, "std": 0.0, "sequences": 1}
    assert agg["root_err_cm"]["sequences"] == 2


def test_acc_integration_baseline_integrates_twice_from_rest():
    a = np.tile([0.0, 0.0, 2.0], (61, 1))
    p = TM.acc_integration(a, FPS)
    assert p[-1, 2] == pytest.approx(0.5 * 2.0 * 1.0 ** 2, rel=0.03)


def test_the_planted_truth_follows_a_walk_whose_feet_stand_still_and_not_one_whose_feet_slide():
    joints = walk(600)
    still = TM.root_errors(RT.planted_truth(joints, FPS), joints[:, 0], FPS)
    assert still["drift_pct"] < 0.5
    # the stance foot creeps forward at 0.12 m/s (10 % of the walking speed, under the contact rule's
    # speed) from where it landed; one foot is always in stance, so planting it loses 10 % of the travel
    slide = joints.copy()
    t = np.arange(len(joints)) / FPS
    for k, foot in enumerate((10, 11)):
        phase = (t / 0.5 + k) % 2.0                      # walk(): stance while phase < 1, 0.5 s each
        slide[:, foot, 2] += np.where(phase < 1.0, 0.12 * phase * 0.5, 0.0)
    contact = RT.foot_contacts(slide, FPS)
    assert 0.3 < contact.mean() < 0.7                                # still counted as contact
    slid = TM.root_errors(RT.planted_truth(slide, FPS), slide[:, 0], FPS)
    assert slid["drift_pct"] == pytest.approx(10.0, abs=1.0)
