"""LiveSession end to end over REAL pseudo-terminals fed by the simulator (no mocks), with the tiny
ONNX model of tests/onnx_fixture.py: connect, calibrate with the wizard, record 10 s, stop, re-solve.

The recorded take is compared with what was streamed (the rig's frames exactly, and the simulator's
sent samples through their bytes); live poses are compared with the offline solve of the recorded
frames, against the online/offline difference the engine itself gives on the same frames."""
import time

import numpy as np
import pytest

from conftest import realtime_engine_shortfall
from onnx_fixture import tiny_model  # noqa: F401  (session fixture)
from gaip_mocap.gaip_blender.calibration import Calibration
from gaip_mocap.gaip_blender.devices.rig import MISSING, specs_for_ports
from gaip_mocap.gaip_blender.devices.sample import free_acceleration
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.importers import load_imu_file
from gaip_mocap.gaip_blender.model_card import DEFAULT_MODEL
from gaip_mocap.gaip_blender.live import wizard
from gaip_mocap.gaip_blender.live.session import LiveSession, wait_until
from gaip_mocap.gaip_blender.rotations import geodesic_angle, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.take_solve import solve_take
from gaip_mocap.gaip_blender.takefile import read_take
from test_calibration import smooth_motion

EXAMPLE = "examples/cmu94_indian_dance.gtake"
QUAT_TOL_DEG = 0.06     # protocol quantisation (WitMotion int16, GAIP 1e-4) of one orientation


def dance(repeat=2):
    """The example dance (model frame), played forward then backward: 20 s of real motion."""
    rec = load_imu_file(EXAMPLE)
    ori, acc = rec.require_calibrated(), rec.acc
    parts_o, parts_a = [ori], [acc]
    for k in range(1, repeat):
        parts_o.append(ori[::-1] if k % 2 else ori)
        parts_a.append(acc[::-1] if k % 2 else acc)
    return np.concatenate(parts_o), np.concatenate(parts_a)


def specs(sim):
    return specs_for_ports(sim.protocol, sim.paths)


def truth_calibration(sim):
    return Calibration(IMU_NAMES, sim.R_GI.copy(), sim.R_BS.copy(), np.zeros((6, 3)))


def angle_deg(a, b):
    return np.degrees(geodesic_angle(a, b))


def rig_frames(session, first, n):
    by_index = {f.index: f for f in session.rig.frames}
    assert all(first + i in by_index for i in range(n)), "rig did not keep all take frames (keep_s)"
    return [by_index[first + i] for i in range(n)]


def assert_take_is_rig_stream(take, frames):
    """Every frame the rig published during the take is in the file, bit for bit (float32)."""
    assert len(take) == len(frames)
    assert np.array_equal(take.quat, np.stack([f.quat for f in frames]).astype(np.float32))
    assert np.array_equal(take.acc, np.stack([f.acc for f in frames]).astype(np.float32))
    assert np.array_equal(take.valid, np.stack([f.valid for f in frames]))
    t = np.array([f.t for f in frames])
    assert np.allclose(take.timestamps, t - t[0], atol=1e-9)


def match_sent(take, log, sensor):
    """Indices into the simulator's sent samples of this sensor matched by each valid take frame, in
    order (a take frame holds the newest sample since the previous frame)."""
    sent = np.stack([q for _, s, q, _ in log if s == sensor])
    got = take.quat[take.valid[:, sensor], sensor].astype(np.float64)
    r_sent, r_got = quat_to_matrix(sent), quat_to_matrix(got)
    idx, j = [], 0
    for k, r in enumerate(r_got):
        window = slice(0, len(sent)) if k == 0 else slice(j, min(j + 400, len(sent)))
        err = angle_deg(r_sent[window], r[None])
        hit = int(np.argmin(err))
        assert err[hit] < QUAT_TOL_DEG, f"sensor {sensor}: take frame {k} matches no streamed sample ({err[hit]:.3f} deg)"
        j = window.start + hit + 1
        idx.append(j - 1)
    return np.array(idx)


def assert_no_sample_lost(take, log, sensor):
    """Each valid take frame's acceleration is the mean of the free accelerations of the samples sent
    since the previous valid frame (the rig's merge rule): no sent sample is missing from the take."""
    idx = match_sent(take, log, sensor)
    assert np.all(np.diff(idx) >= 1)
    rows = [(q, f) for _, s, q, f in log if s == sensor]
    free = np.stack([free_acceleration(q, f) for q, f in rows])
    acc = take.acc[take.valid[:, sensor], sensor]
    for k in range(1, len(idx)):
        want = free[idx[k - 1] + 1:idx[k] + 1].mean(axis=0)
        assert np.abs(acc[k] - want).max() < 0.03, (sensor, k, acc[k], want)
    return idx


def positions(pose):
    return forward_kinematics(np.asarray(pose, np.float64))[1]


def mean_dist_cm(a, b):
    return float(np.linalg.norm(positions(a) - positions(b), axis=-1).mean() * 100)


@pytest.fixture
def engine(tiny_model):
    return Engine(tiny_model[0])


@pytest.fixture(params=["tiny", "shipped"])
def any_engine(request):
    """The tiny test model, and the shipped models/gaip.onnx when it is there. The shipped pair has a root
    translation, and so the foot lock, whose state (which foot is held, and where) the live stream carries
    in from before the take: a foot held when recording starts stays held where it landed, while a re-solve
    of the take starts with both feet free. The lock is checked stream against take elsewhere
    (test_foot_lock.py, test_translation_engine.py); here it is off, so live against online compares the
    pose path itself (blend, smoothing, sensor anchoring)."""
    if request.param == "tiny":
        return Engine(request.getfixturevalue("tiny_model")[0])
    if not DEFAULT_MODEL.is_file():
        pytest.skip("models/gaip.onnx is not there")
    engine = Engine(DEFAULT_MODEL, foot_lock=False)
    if request.node.get_closest_marker("realtime") is not None:
        why = realtime_engine_shortfall(engine)
        if why:
            pytest.skip(why)
    return engine


@pytest.fixture
def cleanup():
    things = []
    yield things.append
    for x in reversed(things):
        x.close() if isinstance(x, Simulator) else x.stop()


@pytest.mark.realtime
def test_connect_calibrate_record_10s_stop_resolve(tmp_path, any_engine, cleanup):
    engine = any_engine
    ori, acc = dance()
    sim = Simulator(ori, acc, protocol="witmotion", seed=3, hold_s=1.8, tpose_s=2.0, link_dir=str(tmp_path),
                    keep_log=True).open()
    cleanup(sim)
    sess = LiveSession(specs(sim), engine=engine, keep_s=30.0).start()
    cleanup(sess)
    assert wait_until(lambda: all(r.connected for r in sess.rig.readers), 3.0)
    assert not sess.status()["calibration"]["valid"]
    sim.start()
    assert wait_until(lambda: (sim.elapsed() or 0) > 0.1, 2.0)
    # wizard: 0.3 s countdown, 1 s hold (inside the simulator's 1.8 s hold), 0.9 s to get into the
    # T-pose, 1 s T-pose (inside its 2 s T-pose)
    st = sess.begin_calibration(countdown_s=0.3, hold_s=1.0, transition_s=0.9, tpose_s=1.0)
    assert st["phase"] == wizard.COUNTDOWN_HOLD and "pelvis" in st["instruction"] and st["remaining_s"] > 0
    seen = set()
    end = time.monotonic() + 6.0
    while time.monotonic() < end:
        st = sess.calibration_status()
        seen.add(st["phase"])
        if st["phase"] in (wizard.DONE, wizard.FAILED):
            break
        time.sleep(0.05)
    assert st["phase"] == wizard.DONE, st["problems"]
    assert {wizard.HOLD, wizard.COUNTDOWN_TPOSE, wizard.TPOSE} <= seen
    cal = sess.calibration
    assert angle_deg(cal.R_GI, sim.R_GI).max() < 2.0 and angle_deg(cal.R_BS, sim.R_BS).max() < 2.0
    assert all(s["calibrated"] for s in sess.status()["sensors"])
    # live poses start once calibrated
    assert wait_until(lambda: sess.latest_pose() is not None, 1.0)

    motion_t0 = sim.phases[2][1]
    assert wait_until(lambda: sim.elapsed() > motion_t0 + 0.1, 5.0)
    t_record = time.monotonic()
    path = sess.record(tmp_path / "take1.gtake", name="take1")
    time.sleep(10.0)
    status = sess.status()
    assert status["recording"]["frames"] > 550
    recorded_s = time.monotonic() - t_record   # under load a sleep overshoots: count against the clock
    rec = sess.stop_recording(wait_s=1.0)
    frames = rig_frames(sess, rec.first_frame, rec.frames)
    sess.stop()
    sim.stop()

    # the take is exactly the rig's stream, with the calibration in it
    take = read_take(path)
    assert take.complete and abs(rec.frames - 60 * recorded_s) <= 15
    assert_take_is_rig_stream(take, frames)
    assert Calibration.from_dict(take.calibration).R_BS == pytest.approx(cal.R_BS)
    assert take.metadata["first_rig_frame"] == rec.first_frame and take.metadata["name"] == "take1"
    # six sensors on independent clocks: a sample that misses its frame is merged into the next one
    # (more often when the engine and other jobs compete for the 2 cores; nothing is lost, see below)
    assert take.valid.mean() > 0.6
    # ... and the take holds every sample the simulator sent, in order: orientations as sent, and
    # accelerations as the mean of the samples merged into a frame
    for s in range(6):
        idx = assert_no_sample_lost(take, sim.log, s)
        assert idx[-1] - idx[0] + 1 <= 1.01 * rec.frames + 3   # about one sample per frame (60 Hz each)

    # live poses vs the engine's own offline and online solves of the recorded frames
    assert rec.poses is not None and rec.poses.shape == (rec.frames, 24, 3, 3) and rec.missing_poses == 0
    solved_off = solve_take(path, engine, "offline")
    solved_on = solve_take(path, engine, "online")
    core = slice(20, rec.frames - 5)   # live had real context before/after the take, the solves clamp
    d_model = mean_dist_cm(solved_on.pose[core], solved_off.pose[core])
    d_live = mean_dist_cm(rec.poses[core], solved_off.pose[core])
    print(f"\nlive vs offline {d_live:.3f} cm, online vs offline {d_model:.3f} cm (mean joint distance, "
          f"frames {core.start}..{core.stop - 1})")
    assert d_model > 0.05                       # the models really differ: the comparison means something
    assert d_live <= 1.05 * d_model + 0.01, (d_live, d_model)
    # with the same input the live path is the online protocol itself (float32 storage of the take aside)
    print(f"live vs online: max {angle_deg(rec.poses[core], solved_on.pose[core]).max():.4f} deg, "
          f"{mean_dist_cm(rec.poses[core], solved_on.pose[core]):.5f} cm")
    assert np.percentile(angle_deg(rec.poses[core], solved_on.pose[core]), 99) < 0.05
    assert mean_dist_cm(rec.poses[core], solved_on.pose[core]) < 0.01


@pytest.mark.realtime
def test_unplug_mid_take_keeps_every_frame_shows_lost_and_resumes(tmp_path, engine, cleanup):
    ori, acc = smooth_motion(T=8 * 60)
    sim = Simulator(ori, acc, protocol="witmotion", seed=4, calibration_phase=False, link_dir=str(tmp_path),
                    keep_log=True).open()
    cleanup(sim)
    sess = LiveSession(specs(sim), engine=engine, calibration=truth_calibration(sim), keep_s=30.0).start()
    cleanup(sess)
    assert wait_until(lambda: all(r.connected for r in sess.rig.readers), 3.0)
    sim.start()
    assert wait_until(lambda: sess.latest_pose() is not None, 2.0)
    path = sess.record(tmp_path / "unplug.gtake")
    time.sleep(0.8)
    sim.unplug(2)
    assert wait_until(lambda: sess.status()["sensors"][2]["state"] == "lost", 1.0)
    st = sess.status()["sensors"]
    assert not st[2]["connected"] and all(st[s]["connected"] for s in (0, 1, 3, 4, 5))
    pose_before = sess.latest_pose().frame
    time.sleep(0.6)
    assert sess.latest_pose().frame > pose_before + 20     # live preview goes on without it
    sim.replug(2)
    assert wait_until(lambda: sess.status()["sensors"][2]["state"] == "ok", 2.0)
    time.sleep(0.8)
    rec = sess.stop_recording()
    frames = rig_frames(sess, rec.first_frame, rec.frames)
    s2 = sess.status()["sensors"][2]
    assert s2["connected"] and s2["reconnects"] == 1 and s2["reconnected_since_calibration"]
    sess.stop()

    take = read_take(path)
    assert take.complete
    assert_take_is_rig_stream(take, frames)                 # every frame that had arrived is there
    assert np.diff(take.timestamps).max() < 1.6 / 60        # no hole in the timeline
    gap = ~take.valid[:, 2]
    assert gap.sum() >= 0.4 * 60                            # marked as not measured while unplugged
    assert take.valid[-20:, 2].sum() >= 12                  # ... and measured again after (merges aside)
    assert any(f.state[2] == MISSING for f in frames)
    assert take.valid[:, [0, 1, 3, 4, 5]].mean() > 0.6      # merged, not lost: checked next
    for s in (0, 1, 3, 4, 5):
        assert_no_sample_lost(take, sim.log, s)             # the others lost nothing
    match_sent(take, sim.log, 2)                            # what is there is what was sent
    kinds = [e[1] for e in rec.events if e[2] == sim.paths[2]]
    assert kinds == ["lost", "connected"]
    assert rec.missing_poses == 0


@pytest.mark.realtime
def test_garbage_burst_no_crash_bounded_loss(tmp_path, engine, cleanup):
    ori, acc = smooth_motion(T=4 * 60)
    sim = Simulator(ori, acc, protocol="gaip", seed=5, calibration_phase=False, keep_log=True).open()
    cleanup(sim)
    sess = LiveSession(specs(sim), engine=engine, calibration=truth_calibration(sim), keep_s=30.0).start()
    cleanup(sess)
    assert wait_until(lambda: sess.connected, 3.0)
    sim.start()
    assert wait_until(lambda: sess.latest_pose() is not None, 2.0)
    path = sess.record(tmp_path / "garbage.gtake")
    time.sleep(0.7)
    rng = np.random.default_rng(0)
    junk = rng.integers(0, 256, 3000, dtype=np.uint8)
    junk[rng.random(3000) < 0.05] = ord("$")
    junk[rng.random(3000) < 0.02] = ord("\n")
    with sim._lock:
        sim.ports[0].write(junk.tobytes())
    time.sleep(1.0)
    # mid-take the file already holds every frame so far (what a crash of the UI would leave)
    n_live = sess.status()["recording"]["frames"]
    partial = read_take(path)
    assert not partial.complete and n_live - 2 <= len(partial) <= n_live + 2
    rec = sess.stop_recording()
    sent = sim.samples_sent.copy()
    sess.stop()
    take = read_take(path)
    assert take.complete and rec.frames > 90 and not rec.error
    assert np.diff(take.timestamps).max() < 1.6 / 60
    lost = sent - sess.rig.assembler.samples
    assert np.all(lost >= 0) and lost.sum() <= 6, lost          # bounded: at most a line per sensor
    assert take.valid.mean() > 0.7         # the burst costs a frame or two per sensor; the rest is load
    st = sess.status()
    assert st["engine"]["errors"] == 0 and sess.rig.callback_errors == 0
    assert st["sensors"][0]["garbage_bytes"] > 1000
    for s in range(6):
        match_sent(take, sim.log, s)


def test_calibrating_while_moving_is_rejected_and_the_old_calibration_stays(tmp_path, cleanup):
    ori, acc = smooth_motion(T=5 * 60)
    sim = Simulator(ori, acc, protocol="gaip", seed=6, calibration_phase=False).open()
    cleanup(sim)
    old = truth_calibration(sim)
    sess = LiveSession(specs(sim), calibration=old).start()     # no engine: calibration and recording only
    cleanup(sess)
    assert wait_until(lambda: sess.connected, 3.0)
    sim.start()
    sess.begin_calibration(countdown_s=0.1, hold_s=0.6, transition_s=0.1, tpose_s=0.6)
    st = wait_until(lambda: sess.calibration_status()["phase"] in (wizard.DONE, wizard.FAILED) and
                    sess.calibration_status(), 4.0)
    assert st and st["phase"] == wizard.FAILED and st["valid"]
    assert any("moved during" in p and "keep it still" in p for p in st["problems"])
    assert sess.calibration is old
    sess.begin_calibration(countdown_s=5.0, hold_s=1.0, transition_s=1.0, tpose_s=1.0)
    sess.cancel_calibration()
    assert sess.calibration_status()["phase"] == wizard.CANCELLED and sess.calibration is old
