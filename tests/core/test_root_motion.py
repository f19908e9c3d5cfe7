"""Root translation from contacts and velocity (gaip_blender.root_motion): the planted foot stays put,
vertical motion comes from the foot or the velocity, the floor option, live == whole take."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import root_motion as RM
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS, rest_joints

FPS = 60.0


def stepping_joints(frames=240, rng=None):
    """Root-relative joints of a walker: the rest joints, each foot swinging back and forth relative
    to the root (the stance foot moves backwards), with a vertical bob."""
    rng = rng or np.random.default_rng(0)
    t = np.arange(frames) / FPS
    j = np.repeat((rest_joints() - rest_joints()[0])[None], frames, axis=0)
    phase = np.sin(2 * np.pi * t)
    for foot, sign in ((10, 1.0), (11, -1.0)):
        j[:, foot, 2] += 0.3 * sign * phase
        j[:, foot, 1] += 0.05 * np.cos(2 * np.pi * t) * sign
    j += rng.normal(scale=1e-4, size=j.shape)
    return j


def world_feet(trans, joints):
    return (REST_OFFSETS[0] + trans)[:, None] + joints[:, list(RM.FOOT_JOINTS)]


def test_a_certain_contact_keeps_that_foot_still_in_the_world_vertically_too():
    joints = stepping_joints()
    contact = np.zeros((len(joints), 2))
    contact[:, 0] = 1.0                               # the left foot is planted throughout
    velocity = np.full((len(joints), 3), 5.0)         # nonsense network velocity: must be ignored
    trans = RM.take_translation(contact, velocity, joints, FPS)
    feet = world_feet(trans, joints)
    assert np.abs(feet[:, 0] - feet[0, 0]).max() < 1e-9
    assert np.abs(feet[:, 1] - feet[0, 1]).max() > 0.1   # the other foot moves


def test_without_contact_the_velocity_is_integrated_including_height():
    joints = stepping_joints(120)
    contact = np.full((120, 2), 0.2)
    velocity = np.tile([0.0, 1.5, 1.0], (120, 1))     # flying up and forward
    trans = RM.take_translation(contact, velocity, joints, FPS)
    np.testing.assert_allclose(trans[-1] - trans[0], [0.0, 1.5 * 119 / FPS, 119 / FPS], atol=1e-9)


def test_weight_ramps_between_the_thresholds():
    assert RM.contact_weight(0.5) == 0.0 and RM.contact_weight(0.9) == 1.0
    assert RM.contact_weight(0.7) == pytest.approx(0.5)
    assert RM.contact_weight(0.3, low=0.2, high=0.4) == pytest.approx(0.5)


def test_a_take_that_starts_standing_keeps_the_rest_height():
    standing = rest_joints() - rest_joints()[0]
    np.testing.assert_allclose(RM.start_translation(standing), 0.0, atol=1e-12)
    crouched = standing.copy()
    crouched[[7, 8, 10, 11], 1] += 0.3                 # feet 30 cm closer to the pelvis
    assert RM.start_translation(crouched)[1] == pytest.approx(-0.3)


def test_floor_option_keeps_feet_above_the_floor_and_is_off_by_default():
    joints = stepping_joints(120)
    contact = np.zeros((120, 2))
    velocity = np.tile([0.0, -1.0, 0.0], (120, 1))    # sinking
    free = RM.take_translation(contact, velocity, joints, FPS)
    floored = RM.take_translation(contact, velocity, joints, FPS, floor=True)
    lowest = lambda tr: ((REST_OFFSETS[0] + tr)[:, None, 1] + joints[:, list(RM.LOWEST_JOINTS), 1]).min(axis=1)  # noqa: E731
    assert lowest(free).min() < RM.FLOOR_Y - 1.0      # nothing clamps by default
    assert lowest(floored).min() >= RM.FLOOR_Y - 1e-9


@pytest.mark.parametrize("floor", [False, True])
def test_live_tracker_equals_the_whole_take(floor):
    rng = np.random.default_rng(3)
    joints = stepping_joints(90, rng)
    contact = rng.uniform(size=(90, 2))
    velocity = rng.normal(size=(90, 3))
    whole = RM.take_translation(contact, velocity, joints, FPS, floor=floor)
    tracker = RM.RootTracker(FPS, floor=floor)
    live = np.stack([tracker.step(c, v, j) for c, v, j in zip(contact, velocity, joints)])
    np.testing.assert_allclose(live, whole, atol=1e-12)
    tracker.reset()
    tracker.origin = np.array([2.0, 9.0, -1.0])      # a restarted stream continues from there (x, z)
    again = tracker.step(contact[0], velocity[0], joints[0])
    np.testing.assert_allclose(again[[0, 2]], [2.0, -1.0])


def test_foot_weight_lets_the_velocity_correct_the_stride():
    joints = stepping_joints(120)
    contact = np.zeros((120, 2))
    contact[:, 0] = 1.0
    velocity = np.tile([0.0, 0.0, 1.0], (120, 1))
    plain = RM.take_translation(contact, velocity, joints, FPS)
    mixed = RM.take_translation(contact, velocity, joints, FPS, foot_weight=0.9)
    feet = world_feet(mixed, joints)
    slide = np.linalg.norm(np.diff(feet[:, 0], axis=0), axis=-1) * FPS
    foot_only = RM.fused_velocity(contact, velocity, joints, FPS)
    expect = 0.9 * foot_only + 0.1 * velocity
    np.testing.assert_allclose(RM.fused_velocity(contact, velocity, joints, FPS, foot_weight=0.9), expect)
    assert np.abs(plain - mixed).max() > 0.05
    # the planted foot slides by the velocity branch's share of the difference, no more
    np.testing.assert_allclose(slide, 0.1 * np.linalg.norm(velocity - foot_only, axis=-1)[1:], atol=1e-9)


def test_plant_offset_puts_the_keyed_poses_supporting_foot_where_the_fused_foot_stood():
    rng = np.random.default_rng(5)
    fused = stepping_joints(120)
    keyed = fused + rng.normal(scale=0.01, size=fused.shape)        # the blended pose: feet a little off
    contact = np.zeros((120, 2))
    contact[:60, 0] = 1.0           # left certain
    contact[60:90, 1] = 0.7         # right half way between the thresholds
    contact[90:] = 0.2              # nobody on the ground
    trans = RM.take_translation(contact, np.zeros((120, 3)), fused, FPS, foot_weight=1.0)
    fixed = trans + RM.plant_offset(contact, keyed, fused, foot_weight=1.0)
    # certain contact: the keyed foot is exactly where the fused one was
    np.testing.assert_allclose(world_feet(fixed, keyed)[:60, 0], world_feet(trans, fused)[:60, 0], atol=1e-12)
    # half weight: half of the difference is taken away
    d = keyed[60:90, 11] - fused[60:90, 11]
    np.testing.assert_allclose(fixed[60:90] - trans[60:90], -0.5 * d, atol=1e-12)
    # no contact: no offset; and the offset never accumulates (it is per frame)
    assert np.all(fixed[90:] == trans[90:])
    assert np.abs(fixed - trans).max() < 0.05
    # the fusion's foot_weight scales it
    np.testing.assert_allclose(RM.plant_offset(contact, keyed, fused, foot_weight=0.5),
                               0.5 * RM.plant_offset(contact, keyed, fused, foot_weight=1.0), atol=1e-12)


def test_the_stride_gain_scales_the_planted_foots_share_only():
    rng = np.random.default_rng(7)
    contact = rng.uniform(0, 1, size=(50, 2))
    velocity = rng.normal(size=(50, 3))
    joints = rng.normal(scale=0.1, size=(50, 24, 3))
    base = RM.fused_velocity(contact, velocity, joints, FPS, foot_weight=0.8)
    foot = base - RM.fused_velocity(contact, velocity, np.zeros_like(joints), FPS, foot_weight=0.8)  # w * v_foot
    gained = RM.fused_velocity(contact, velocity, joints, FPS, foot_weight=0.8, stride_gain=1.1)
    np.testing.assert_allclose(gained, base + 0.1 * foot, atol=1e-12)
    whole = RM.take_translation(contact, velocity, joints, FPS, foot_weight=0.8, stride_gain=1.1)
    tracker = RM.RootTracker(FPS, foot_weight=0.8, stride_gain=1.1)
    live = np.stack([tracker.step(c, v, j) for c, v, j in zip(contact, velocity, joints)])
    np.testing.assert_allclose(live, whole, atol=1e-12)


def test_one_live_frame_plants_and_fuses_as_the_whole_take():
    rng = np.random.default_rng(7)
    fused = stepping_joints(60, rng)
    keyed = fused + rng.normal(scale=0.01, size=fused.shape)
    contact = rng.uniform(size=(60, 2))
    contact[::7] = contact[::7, ::-1]                       # either foot supporting
    velocity = rng.normal(size=(60, 3))
    settings = dict(low=0.3, high=0.8, foot_weight=0.8)
    whole = RM.take_translation(contact, velocity, fused, FPS, stride_gain=1.2, **settings)
    tracker = RM.RootTracker(FPS, stride_gain=1.2, **settings)
    live = np.stack([tracker.step(c, v, j) for c, v, j in zip(contact, velocity, fused)])
    np.testing.assert_allclose(live, whole, atol=1e-12)
    planted = RM.planted(whole, contact, keyed, fused, **settings)
    frames = np.stack([RM.planted(whole[t], contact[t], keyed[t], fused[t], **settings) for t in range(60)])
    np.testing.assert_allclose(frames, planted, atol=1e-15)
    assert np.abs(planted - whole).max() > 1e-3
