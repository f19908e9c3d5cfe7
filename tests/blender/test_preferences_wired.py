"""The extension preferences change what the operators do: a model file set there is the one the bake
(and live preview) loads, the port and protocol fill an empty live Ports field at Connect, the take
folder decides where a recording is written, and fps is the scene rate takes are keyed at."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model  # noqa: E402,F401
from test_live_capture import live_scene, sim, tick_until  # noqa: E402,F401

ext = load_extension_package()
pytestmark = pytest.mark.blender
live_runtime = ext.blender.live_runtime
EXAMPLE = "examples/cmu94_indian_dance.gtake"


@pytest.fixture
def prefs(extension):
    """The extension enabled as an add-on, so its preferences exist (removed afterwards)."""
    addons = bpy.context.preferences.addons
    entry = addons.get(extension.__name__) or addons.new()
    entry.module = extension.__name__
    p = extension.blender.preferences.get_preferences()
    assert p is not None
    yield p
    addons.remove(entry)
    assert extension.blender.preferences.get_preferences() is None


def test_preferences_model_file_is_the_one_the_bake_loads(prefs, empty_scene, tmp_path, tiny_model):
    bogus = tmp_path / "not_a_model.onnx"
    prefs.model_file = str(bogus)
    with pytest.raises(RuntimeError, match="not_a_model.onnx"):
        bpy.ops.gaip.import_imu_take(filepath=EXAMPLE, mode='ONLINE', target='__NEW__')
    assert not [a for a in bpy.data.actions if a.get("gaip_source")]          # nothing baked
    # the operator's own Model field still wins over the preferences
    assert bpy.ops.gaip.import_imu_take(filepath=EXAMPLE, mode='ONLINE', target='__NEW__',
                                        model_path=str(tiny_model[0])) == {'FINISHED'}
    prefs.model_file = ""
    assert ext.blender.baking.preferred_model("") is None                  # the shipped model


def test_preferences_port_protocol_take_folder_and_fps_drive_live_capture(prefs, live_scene, sim, tmp_path):
    scene, obj = live_scene
    s = scene.gaip_live
    s.protocol, s.ports, s.takes_dir, s.take_name = 'WITMOTION', "", "", "pref"
    prefs.protocol, prefs.port = 'GAIP', sim.paths[0]
    prefs.take_folder = str(tmp_path / "pref_takes")
    prefs.fps = 30
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    sess = live_runtime.get().session
    sess.set_calibration(ext.gaip_blender.calibration.Calibration(
        ext.gaip_blender.skeleton.IMU_NAMES, sim.R_GI.copy(), sim.R_BS.copy(), np.zeros((6, 3))))
    assert s.ports == sim.paths[0] and s.protocol == 'GAIP'                  # prefilled from preferences
    assert tick_until(lambda: sess.connected, 3.0)
    sim.start()
    assert bpy.ops.gaip.live_record() == {'FINISHED'}
    assert tick_until(lambda: sess.status()["recording"]["frames"] >= 40, 3.0)
    assert bpy.ops.gaip.live_stop() == {'FINISHED'}
    path = tmp_path / "pref_takes" / "pref_001.gtake"
    assert path.is_file() and s.takes[0].filepath == str(path)
    assert not (tmp_path / "takes").exists()
    n = len(ext.gaip_blender.takefile.read_take(path))
    assert n == s.takes[0].frames >= 40
    # keyed at the preferences' 30 fps: the model's 60 Hz poses keep their times (two a frame)
    action = bpy.data.actions[s.takes[0].action]
    assert scene.render.fps == 30 and scene.render.fps_base == 1.0
    assert scene.frame_end == int(np.ceil(1 + (n - 1) / 2 - 1e-6))
    start, end = action.frame_range
    assert start == 1 and abs(end - (1 + (n - 1) / 2)) < 1e-3
