"""Live capture in Blender, end to end over a real pseudo-terminal (simulated GAIP hub) with the tiny
ONNX model: the operators and the tick function are driven directly (timers never fire under the
bpy module). Connect, calibrate with the wizard, record, stop (online keys), re-solve offline (keys
replaced by the offline solve), re-bake, rename, delete, disconnect. Poses are checked against FK."""
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model  # noqa: E402,F401
from gaip_mocap.gaip_blender import blender_space  # noqa: E402
from gaip_mocap.gaip_blender.devices.simulator import Simulator  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402
from gaip_mocap.gaip_blender.importers import load_imu_file  # noqa: E402
from gaip_mocap.gaip_blender.rotations import quat_conjugate, quat_multiply  # noqa: E402
from blender_support import world_heads  # noqa: E402

ext = load_extension_package()
pytestmark = pytest.mark.blender
live_tick = ext.blender.live_tick
live_runtime = ext.blender.live_runtime
EXAMPLE = "examples/cmu94_indian_dance.gtake"


def quat_angle(a, b):
    rel = quat_multiply(quat_conjugate(a / np.linalg.norm(a, axis=-1, keepdims=True)),
                        b / np.linalg.norm(b, axis=-1, keepdims=True))
    return 2 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))




def tick_until(cond, timeout):
    """Call the tick as Blender's timer would (sleeping what it asks, at most 10 ms) until cond()."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        interval = live_tick.tick(bpy.context)
        assert interval is not None and 0 < interval <= 0.05
        if cond():
            return True
        time.sleep(min(interval, 0.01))
    return cond()


class FakeLayout:
    """Accepts every layout call (Blender gives panels no layout headless); records label texts."""

    def __init__(self, texts):
        self.texts = texts

    def label(self, text="", **kw):
        self.texts.append(text)

    def __getattr__(self, name):
        return lambda *a, **kw: FakeLayout(self.texts)


def draw_panels(context):
    """Run the Live Capture and Takes panels' draw code; returns the label texts."""
    texts = []
    for cls in (ext.ui.live_panel.GAIP_PT_live, ext.ui.live_panel.GAIP_PT_takes):
        panel = type("P", (), {"layout": FakeLayout(texts)})()
        cls.draw(panel, context)
    return texts


def keyed_quats(obj, action, amap, frames):
    got = ext.blender.keyframing.action_bone_quats(action, amap.names, [1 + f for f in frames], obj)
    return np.stack([got[n] for n in amap.names], axis=1)      # (F,24,4)


def expected_quats(amap, pose, frames):
    want, _ = amap.convert(np.asarray(pose, np.float64)[frames])
    return np.stack([want[n] for n in amap.names], axis=1)


@pytest.fixture
def sim():
    rec = load_imu_file(EXAMPLE)
    s = Simulator(rec.require_calibrated(), rec.acc, protocol="gaip", seed=8, hold_s=1.8, tpose_s=2.0).open()
    yield s
    s.close()


@pytest.fixture
def live_scene(extension, empty_scene, tiny_model, tmp_path):
    obj = ext.blender.armature.build_smpl_armature(empty_scene.collection, "Performer")
    s = empty_scene.gaip_live
    s.protocol = 'GAIP'
    s.model_path = str(tiny_model[0])
    s.target = obj
    s.takes_dir = str(tmp_path / "takes")
    s.countdown_s, s.hold_s, s.transition_s, s.tpose_s = 0.3, 1.0, 0.9, 1.0
    yield empty_scene, obj
    if live_runtime.get().session is not None:
        bpy.ops.gaip.live_disconnect()


@pytest.mark.realtime
def test_connect_calibrate_record_stop_resolve_rename_delete(live_scene, sim, tiny_model, tmp_path):
    scene, obj = live_scene
    s = scene.gaip_live
    s.ports = sim.paths[0]
    draw_panels(bpy.context)
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    rt = live_runtime.get()
    sess = rt.session
    assert sess is not None and rt.target == obj.name
    assert bpy.app.timers.is_registered(live_tick.timer_callback)
    assert tick_until(lambda: sess.connected, 3.0)
    sim.start()
    assert tick_until(lambda: all(r["state"] == "ok" for r in sess.status()["sensors"]), 2.0)
    rows = ext.ui.live_panel.sensor_rows(sess.status())
    assert len(rows) == 6 and all("connected" in text and "not calibrated" in text for _, text, _ in rows)

    assert "Not calibrated" in draw_panels(bpy.context)
    assert bpy.ops.gaip.live_calibrate() == {'FINISHED'}
    assert tick_until(lambda: sess.calibration_status()["phase"] == "hold", 2.0)
    assert any("hold the pelvis sensor still" in t for t in draw_panels(bpy.context))
    assert tick_until(lambda: sess.calibration_status()["phase"] in ("done", "failed"), 6.0)
    cal = sess.calibration_status()
    assert cal["phase"] == "done", cal["problems"]
    assert ext.ui.live_panel.calibration_lines(cal)[0][0] == "Calibration valid"
    assert all("calibrated" in text and "not" not in text for _, text, _ in
               ext.ui.live_panel.sensor_rows(sess.status()))

    # the tick puts the newest pose on the armature: bone heads where FK puts the joints
    assert tick_until(lambda: rt.last_pose is not None and rt.applied > 10, 2.0)
    amap = rt.armature_map(obj)
    lp = rt.last_pose
    _, pos = forward_kinematics(lp.pose.astype(np.float64))
    assert np.abs(world_heads(obj, amap.names) - blender_space.smpl_to_blender(pos)).max() < 1e-4
    assert len(sess.applied_latency) > 10
    conv = rt.converter
    assert conv.direct and lp.converted is not None and lp.converted[0] is conv   # converted off the main thread
    want = expected_quats(amap, lp.pose[None], [0])[0]
    assert quat_angle(conv(lp.pose), want).max() < 1e-6

    assert tick_until(lambda: sim.elapsed() > sim.phases[2][1] + 0.1, 5.0)
    assert bpy.ops.gaip.live_record() == {'FINISHED'}
    assert sess.recording
    assert tick_until(lambda: sess.status()["recording"]["frames"] >= 150, 4.0)
    assert any(t.startswith("Recording take_001") for t in draw_panels(bpy.context))
    assert bpy.ops.gaip.live_stop() == {'FINISHED'}
    assert not sess.recording and len(s.takes) == 1
    item = s.takes[0]
    path = tmp_path / "takes" / "take_001.gtake"
    assert item.filepath == str(path) and path.is_file() and item.name == "take_001" and item.frames >= 150
    action = bpy.data.actions[item.action]
    assert action["gaip_mode"] == "online" and obj.animation_data.action == action
    assert (scene.frame_start, scene.frame_end) == (1, item.frames)

    # the online keys are the live poses: the engine's online protocol over the recorded frames
    engine = ext.blender.baking.get_engine(str(tiny_model[0]))
    solve = ext.gaip_blender.take_solve.solve_take
    online, offline = solve(path, engine, "online").pose, solve(path, engine, "offline").pose
    core = list(range(20, item.frames - 5, 13))   # live had context before/after the take
    live_err = quat_angle(keyed_quats(obj, action, amap, core), expected_quats(amap, online, core))
    assert np.degrees(live_err).max() < 0.5
    gap = quat_angle(expected_quats(amap, offline, core), expected_quats(amap, online, core))
    assert np.degrees(gap).max() > 1.0             # online and offline keys can be told apart

    # Re-solve offline: the same Action now holds the offline solve
    draw_panels(bpy.context)
    assert bpy.ops.gaip.take_resolve_offline(index=0) == {'FINISHED'}
    action = bpy.data.actions[item.action]
    assert item.action == "take_001" and action["gaip_mode"] == "offline" and item.mode == "offline"
    assert obj.animation_data.action == action and len([a for a in bpy.data.actions if "take" in a.name]) == 1
    frames = list(range(0, item.frames, 17))
    assert quat_angle(keyed_quats(obj, action, amap, frames), expected_quats(amap, offline, frames)).max() < 1e-4
    scene.frame_set(1 + frames[3])
    _, pos = forward_kinematics(offline[frames[3]].astype(np.float64))
    assert np.abs(world_heads(obj, amap.names) - blender_space.smpl_to_blender(pos)).max() < 1e-4

    # Live > Mirror mean off: the re-solve keys the one-pass offline solve (on, the default, keyed the mean)
    scene.gaip_live.mirror = False
    assert bpy.ops.gaip.take_resolve_offline(index=0) == {'FINISHED'}
    single = solve(path, ext.blender.baking.get_engine(str(tiny_model[0]), mirror=False), "offline").pose
    action = bpy.data.actions[item.action]
    assert quat_angle(keyed_quats(obj, action, amap, frames), expected_quats(amap, single, frames)).max() < 1e-4
    assert np.degrees(quat_angle(expected_quats(amap, single, frames), expected_quats(amap, offline, frames))).max() > 0.1
    scene.gaip_live.mirror = True

    # Re-bake online gives back exactly the online protocol
    assert bpy.ops.gaip.take_rebake(index=0, mode='ONLINE') == {'FINISHED'}
    action = bpy.data.actions[item.action]
    assert quat_angle(keyed_quats(obj, action, amap, frames), expected_quats(amap, online, frames)).max() < 1e-4

    # Rename: file and Action; Delete: Action removed, file kept in deleted/
    assert bpy.ops.gaip.take_rename(index=0, name="dance") == {'FINISHED'}
    assert item.name == "dance" and (tmp_path / "takes" / "dance.gtake").is_file() and not path.exists()
    assert item.action == "dance" and "dance" in bpy.data.actions and "take_001" not in bpy.data.actions
    assert bpy.ops.gaip.take_delete(index=0) == {'FINISHED'}
    assert len(s.takes) == 0 and "dance" not in bpy.data.actions
    assert (tmp_path / "takes" / "deleted" / "dance.gtake").is_file()
    assert bpy.ops.gaip.takes_refresh() == {'FINISHED'} and len(s.takes) == 0   # deleted/ is not listed

    assert bpy.ops.gaip.live_disconnect() == {'FINISHED'}
    assert live_runtime.get().session is None and not bpy.app.timers.is_registered(live_tick.timer_callback)
    assert live_tick.tick(bpy.context) is None
    assert not sess.connected


def test_disconnect_while_recording_keeps_the_take(live_scene, sim, tmp_path):
    scene, obj = live_scene
    s = scene.gaip_live
    s.ports = sim.paths[0]
    s.take_name = "crashy"
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    sess = live_runtime.get().session
    assert tick_until(lambda: sess.connected, 3.0)
    sim.start()
    assert bpy.ops.gaip.live_record() == {'FINISHED'}   # uncalibrated: raw data is recorded anyway
    assert tick_until(lambda: sess.status()["recording"]["frames"] >= 30, 3.0)
    assert bpy.ops.gaip.live_disconnect() == {'FINISHED'}
    take = ext.gaip_blender.takefile.read_take(tmp_path / "takes" / "crashy_001.gtake")
    assert take.complete and len(take) >= 30 and take.calibration is None
    assert len(s.takes) == 1 and s.takes[0].frames == len(take) and s.takes[0].action == ""


def test_ports_are_checked_before_connecting(live_scene):
    scene, _ = live_scene
    s = scene.gaip_live
    s.protocol = 'WITMOTION'
    s.ports = "/dev/ttyUSB0, /dev/ttyUSB1"
    with pytest.raises(RuntimeError, match="WitMotion needs 6 ports"):
        bpy.ops.gaip.live_connect()
    s.protocol = 'HIPNUC'
    with pytest.raises(RuntimeError, match="HiPNUC HI221 hub needs one port, got 2"):
        bpy.ops.gaip.live_connect()
    assert live_runtime.get().session is None


def test_sensor_rows_show_a_lost_sensor():
    status = {"sensors": [{"label": "head", "connected": False, "state": "lost", "rate_hz": 0.0,
                           "age_s": 2.5, "drop_pct": 40.0, "calibrated": True,
                           "reconnected_since_calibration": False}]}
    (label, text, icon), = ext.ui.live_panel.sensor_rows(status)
    assert label == "head" and text.startswith("lost") and "2.5 s ago" in text and icon == 'ERROR'


@pytest.mark.parametrize("protocol", ['GAIP', 'HIPNUC'])
def test_simulator_button_streams_a_take_to_connect_to(live_scene, protocol):
    import os
    from pathlib import Path
    scene, obj = live_scene
    s = scene.gaip_live
    s.protocol = protocol
    s.sim_take = str(Path(EXAMPLE).resolve())
    assert bpy.ops.gaip.live_simulator() == {'FINISHED'}
    rt = live_runtime.get()
    sim = rt.simulator
    assert sim is not None and sim.protocol == protocol.lower()
    assert s.ports == sim.paths[0] and os.path.exists(sim.paths[0])
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    assert live_runtime.get().simulator is sim        # connecting keeps the simulator running
    sess = live_runtime.get().session
    assert tick_until(lambda: all(r["state"] == "ok" for r in sess.status()["sensors"]), 3.0)
    assert bpy.ops.gaip.live_disconnect() == {'FINISHED'}
    assert not os.path.exists(sim.paths[0]) or not sim.ports[0].connected
