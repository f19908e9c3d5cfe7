"""Calibration (docs/references.md#calibration) of simulator streams: the simulator hides random mounting rotations and a
z-up IMU world frame with a random heading; calibration must recover both within 2 degrees."""
import json

import numpy as np
import pytest

from gaip_mocap.gaip_blender import calibration as cal
from gaip_mocap.gaip_blender.devices import gaip_line, witmotion
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES


def smooth_motion(T=180, seed=0):
    """Model-frame bone orientations (T,6,3,3) and free accelerations (T,6,3) that move a lot."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None, None] / 60.0
    amp, freq, phase = rng.normal(size=(1, 6, 3)), rng.uniform(0.3, 1.5, (1, 6, 3)), rng.uniform(0, 6, (1, 6, 3))
    ori = axis_angle_to_matrix(amp * np.sin(2 * np.pi * freq * t + phase))
    acc = 3.0 * np.cos(2 * np.pi * freq * t + phase)
    return ori, acc


def decoded(sim, t0, t1, rate=60.0):
    """Sample the simulator's timeline and pass every sample through its protocol's real bytes."""
    decs = [witmotion.WitMotionDecoder() if sim.protocol == "witmotion" else gaip_line.GaipLineDecoder()
            for _ in sim.ports]
    quats, accs = [], []
    for t in np.arange(t0, t1, 1.0 / rate):
        q, a = np.full((sim.n_sensors, 4), np.nan), np.full((sim.n_sensors, 3), np.nan)
        for p, (dec, data) in enumerate(zip(decs, sim.frame_bytes(t))):
            for s in dec.feed(data, t):
                slot = p if sim.protocol == "witmotion" else s.sensor
                q[slot], a[slot] = s.quat, s.acc
        quats.append(q)
        accs.append(a)
    return np.array(quats), np.array(accs)


def windows(sim, margin=0.3):
    (_, h0, h1), (_, p0, p1) = sim.phases[:2]
    hold = decoded(sim, h0 + margin, h1 - margin)
    tpose = decoded(sim, p0 + margin, p1 - margin)
    return (*hold, None), (*tpose, None)


def angle_deg(a, b):
    return np.degrees(geodesic_angle(a, b))


@pytest.mark.parametrize("protocol", ["witmotion", "gaip"])
def test_recovers_mounting_and_frame_within_2_degrees(protocol):
    ori, acc = smooth_motion()
    sim = Simulator(ori, acc, protocol=protocol, seed=11, hold_s=2.0, tpose_s=2.0)
    c = cal.calibrate(*windows(sim), held=sim.held)
    assert angle_deg(c.R_GI, sim.R_GI).max() < 2.0
    assert angle_deg(c.R_BS, sim.R_BS).max() < 2.0
    # the random truth really needed calibrating (not near identity)
    assert angle_deg(sim.R_BS, np.eye(3)).min() > 10
    # applied to the motion, raw bytes give back the model-frame motion
    m0 = sim.phases[2][1]
    q, a = decoded(sim, m0, m0 + 2.5)
    ori_m, acc_m = c.apply(q, a)
    truth = [sim.truth_model_frame(t) for t in np.arange(m0, m0 + 2.5, 1 / 60)]
    r_mb = np.stack([r @ sim.R_BS for r, _ in truth])
    a_m = np.stack([x for _, x in truth])
    assert np.percentile(angle_deg(ori_m, r_mb), 99) < 2.0
    assert np.percentile(np.linalg.norm(acc_m - a_m, axis=-1), 99) < 0.5


def test_per_sensor_headings_need_all_sensors_held_and_are_recovered():
    ori, acc = smooth_motion(seed=1)
    everyone = tuple(range(6))
    sim = Simulator(ori, acc, protocol="gaip", seed=5, hold_s=2.0, tpose_s=2.0, shared_heading=False,
                    held=everyone, hold_alignment="flat")
    hold, tpose = windows(sim)
    c = cal.calibrate(hold, tpose, held=everyone, hold_alignment="flat")
    assert angle_deg(c.R_GI, sim.R_GI).max() < 2.0
    assert angle_deg(c.R_BS, sim.R_BS).max() < 2.0
    # holding only the pelvis sensor cannot know the others' headings: wrong by the heading difference
    one = cal.calibrate(hold, tpose, held=(5,), hold_alignment="flat")
    assert angle_deg(one.R_GI, sim.R_GI).max() > 5.0


def test_moving_sensor_is_rejected_by_name():
    ori, acc = smooth_motion()
    sim = Simulator(ori, acc, protocol="gaip", seed=2, hold_s=2.0, tpose_s=2.0, moving_in_hold={1})
    with pytest.raises(cal.CalibrationError) as e:
        cal.calibrate(*windows(sim))
    kinds = {(p.sensor, p.step, p.kind) for p in e.value.problems}
    assert kinds == {("right_forearm", "tpose", "moving")}
    assert "right_forearm" in str(e.value) and "keep it still" in str(e.value)


def test_inconsistent_gravity_is_rejected_by_name():
    ori, acc = smooth_motion()
    sim = Simulator(ori, acc, protocol="witmotion", seed=3, hold_s=2.0, tpose_s=2.0, bad_gravity={4, 5})
    with pytest.raises(cal.CalibrationError) as e:
        cal.calibrate(*windows(sim))
    kinds = {(p.sensor, p.step, p.kind) for p in e.value.problems}
    assert kinds == {("pelvis", "hold", "gravity"), ("head", "tpose", "gravity"), ("pelvis", "tpose", "gravity")}
    assert "4.9 m/s^2" in str(e.value) and "range" in str(e.value)


def test_missing_sensor_is_reported():
    ori, acc = smooth_motion()
    sim = Simulator(ori, acc, protocol="gaip", seed=4, hold_s=2.0, tpose_s=2.0)
    hold, (q, a, _) = windows(sim)
    q[:, 2] = np.nan
    with pytest.raises(cal.CalibrationError, match="left_lower_leg': no data during the T-pose"):
        cal.calibrate(hold, (q, a, None))


def test_dict_round_trip_and_take_header_forms():
    ori, acc = smooth_motion()
    sim = Simulator(ori, acc, protocol="gaip", seed=6, hold_s=2.0, tpose_s=2.0)
    c = cal.calibrate(*windows(sim))
    d = json.loads(json.dumps(c.to_dict()))
    c2 = cal.Calibration.from_dict(d)
    q, a = decoded(sim, 5.0, 5.5)
    for x, y in zip(c.apply(q, a), c2.apply(q, a)):
        assert np.allclose(x, y)
    assert c2.sensor_labels == IMU_NAMES and "R_GI_per_sensor" not in d
    # the take format's minimal identity calibration reads too
    from gaip_mocap.gaip_blender.takefile import identity_calibration
    ident = cal.Calibration.from_dict(json.loads(json.dumps(identity_calibration(6))), sensor_labels=IMU_NAMES)
    o, _ = ident.apply(q, a)
    assert np.allclose(o, quat_to_matrix(q))
    bad = dict(d, R_BS=d["R_BS"][:5])
    with pytest.raises(InputError, match="sensor_labels"):
        cal.Calibration.from_dict(bad, path="take.gtake")
    bad = dict(d, acc_offset=[[0, 0, "x"]] * 6)
    with pytest.raises(InputError, match="acc_offset"):
        cal.Calibration.from_dict(bad, path="take.gtake")
