"""Live preview moves the character (blender/live_tick.py, live_runtime.Runtime.apply_pose), the take's
online keys carry the live translation, and Re-solve offline replaces rotations and location: over a
real pseudo-terminal (simulated GAIP hub), with the tiny pose model and a tiny translation graph."""
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model, tiny_pair  # noqa: E402,F401
from blender_support import world_heads  # noqa: E402
from gaip_mocap.gaip_blender.blender_space import SMPL_TO_BLENDER  # noqa: E402
from gaip_mocap.gaip_blender.devices.simulator import Simulator  # noqa: E402
from gaip_mocap.gaip_blender.importers import load_imu_file  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS  # noqa: E402

ext = load_extension_package()
pytestmark = pytest.mark.blender
live_tick = ext.blender.live_tick
live_runtime = ext.blender.live_runtime
EXAMPLE = "examples/cmu94_indian_dance.gtake"


def tick_until(cond, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        live_tick.tick(bpy.context)
        if cond():
            return True
        time.sleep(0.005)
    return cond()


@pytest.fixture
def live(extension, empty_scene, tiny_pair, tmp_path):
    rec = load_imu_file(EXAMPLE)
    sim = Simulator(rec.require_calibrated(), rec.acc, protocol="gaip", seed=5, hold_s=1.8, tpose_s=2.0).open()
    obj = ext.blender.armature.build_smpl_armature(empty_scene.collection, "Walker")
    s = empty_scene.gaip_live
    s.protocol, s.ports, s.model_path, s.target = 'GAIP', sim.paths[0], str(tiny_pair[0]), obj
    s.takes_dir = str(tmp_path / "takes")
    s.countdown_s, s.hold_s, s.transition_s, s.tpose_s = 0.3, 1.0, 0.9, 1.0
    yield empty_scene, obj, sim
    if live_runtime.get().session is not None:
        bpy.ops.gaip.live_disconnect()
    sim.close()


def root_head(obj):
    return world_heads(obj, ("Pelvis",))[0]


def test_live_root_moves_and_the_take_keeps_it(live):
    scene, obj, sim = live
    s = scene.gaip_live
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    rt = live_runtime.get()
    sess = rt.session
    assert sess.engine.translation is not None
    assert tick_until(lambda: sess.connected, 3.0)
    sim.start()
    assert bpy.ops.gaip.live_calibrate() == {'FINISHED'}
    assert tick_until(lambda: sess.calibration_status()["phase"] in ("done", "failed"), 8.0)
    assert sess.calibration_status()["phase"] == "done"
    assert tick_until(lambda: rt.last_pose is not None and rt.applied > 20, 3.0)

    # on: the evaluated root sits where the live translation puts it, and it has moved
    lp = rt.last_pose
    assert lp.trans is not None
    np.testing.assert_allclose(root_head(obj), (REST_OFFSETS[0] + lp.trans) @ SMPL_TO_BLENDER.T, atol=1e-4)
    assert np.linalg.norm(lp.trans - ext.gaip_blender.root_motion.start_translation(lp.joints)) > 0
    # in place: held at rest; off: left where it was
    s.translation = 'INPLACE'
    assert tick_until(lambda: rt.last_pose is not lp, 1.0)
    np.testing.assert_allclose(obj.pose.bones["Pelvis"].location, 0.0, atol=1e-9)
    obj.pose.bones["Pelvis"].location = (0.3, 0.2, 0.1)
    s.translation = 'OFF'
    seen = rt.last_pose
    assert tick_until(lambda: rt.last_pose is not seen, 1.0)
    np.testing.assert_allclose(obj.pose.bones["Pelvis"].location, (0.3, 0.2, 0.1), atol=1e-6)
    s.translation = 'ON'

    # a take's online keys carry the live translation; Re-solve offline replaces it
    assert bpy.ops.gaip.live_record() == {'FINISHED'}
    assert tick_until(lambda: sess.status()["recording"]["frames"] >= 90, 4.0)
    assert bpy.ops.gaip.live_stop() == {'FINISHED'}
    item = s.takes[0]
    action = bpy.data.actions[item.action]
    assert action["gaip_translation"] == "on"
    frame = 40
    online = world_heads(obj, ("Pelvis",), 1 + frame)[0]
    assert bpy.ops.gaip.take_resolve_offline(index=0) == {'FINISHED'}
    engine = ext.blender.baking.get_engine(str(s.model_path))
    offline = ext.gaip_blender.take_solve.solve_take(item.filepath, engine, "offline").trans
    now = world_heads(obj, ("Pelvis",), 1 + frame)[0]
    np.testing.assert_allclose(now, (REST_OFFSETS[0] + offline[frame]) @ SMPL_TO_BLENDER.T, atol=1e-3)
    assert np.linalg.norm(now - online) > 1e-4
