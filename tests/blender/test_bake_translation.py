"""Root translation in a bake (blender/baking.py + keyframing), with the shipped model files: a walking
take's root, as Blender evaluates it, follows the engine's translation within 1 mm; the foot the engine
plants does not move; the feet stay slow while the ground truth says they are on the ground; the three
key modes; re-baking replaces rotations and location; a model without translation bakes in place and
says so once."""
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401
from blender_support import world_heads  # noqa: E402
from gaip_mocap.gaip_blender import root_motion  # noqa: E402
from gaip_mocap.gaip_blender.blender_space import SMPL_TO_BLENDER  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS  # noqa: E402
from gaip_mocap.gaip_blender.takefile import read_take  # noqa: E402
from gaip_mocap.mocap_data import root_truth, translation_metrics  # noqa: E402

ext = load_extension_package()
pytestmark = pytest.mark.blender
WALK = Path(__file__).resolve().parents[1] / "fixtures" / "takes" / "cmu07_05_walk.gtake"
FEET = ("L_Foot", "R_Foot")  # joints 10, 11 (root_motion.FOOT_JOINTS) in the SMPL scheme
MM = 1e-3


@pytest.fixture(scope="module")
def shipped_engine(extension):
    engine = ext.blender.baking.get_engine(None)
    assert engine.translation is not None, engine.translation_note
    return engine


@pytest.fixture(scope="module")
def walk_baked(extension, shipped_engine):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    results, obj = baking.bake_files(bpy.context.scene, [WALK], shipped_engine, "offline", baking.NEW)
    assert results[0].ok and results[0].translation == "on", results[0]
    solved = ext.gaip_blender.take_solve.solve_take(WALK, shipped_engine, "offline")
    frames = range(1, len(solved) + 1)
    heads = np.array([world_heads(obj, ("Pelvis",) + FEET, f) for f in frames])
    return obj, solved, heads


def test_the_evaluated_root_follows_the_engine_within_a_millimetre(walk_baked):
    obj, solved, heads = walk_baked
    expected = (REST_OFFSETS[0] + solved.trans) @ SMPL_TO_BLENDER.T   # armature at the origin, scale 1
    err = np.linalg.norm(heads[:, 0] - expected, axis=-1)
    assert err.max() < MM, err.max()
    travelled = np.linalg.norm(heads[-1, 0, :2] - heads[0, 0, :2])
    assert travelled > 2.0                                             # it walked (about 3 m in 4 s)
    assert abs(heads[:, 0, 2].mean() - heads[0, 0, 2]) < 0.1           # up stayed up: no sinking or rising


def test_the_foot_the_engine_plants_stays_put_in_the_scene(walk_baked):
    _, solved, heads = walk_baked
    tm = ext.blender.baking.get_engine(None).translation
    side = np.argmax(solved.contact, axis=1)
    locked = root_motion.contact_weight(solved.contact[np.arange(len(side)), side], tm.low, tm.high) >= 1.0
    locked[0] = False
    assert locked.mean() > 0.3, locked.mean()                          # walking: a foot is down most of the time
    feet = heads[:, 1:]
    rows = np.flatnonzero(locked)
    step = np.linalg.norm(feet[rows, side[rows]] - feet[rows - 1, side[rows]], axis=-1)
    assert step.max() < MM, step.max()


def test_feet_are_slow_while_the_ground_truth_has_them_on_the_ground(walk_baked):
    _, solved, heads = walk_baked
    take = read_take(WALK)
    true = translation_metrics.true_world_joints(take.gt_pose, take.gt_trans)
    contact = root_truth.foot_contacts(true, take.fps)[1:]
    speed = np.linalg.norm(np.diff(heads[:, 1:], axis=0), axis=-1) * take.fps
    assert contact.mean() > 0.3
    assert speed[contact].mean() < root_truth.CONTACT_SPEED, speed[contact].mean()


def _location_curves(obj):
    from gaip_mocap.blender.keyframing import LOC_PATH
    action = obj.animation_data.action
    if hasattr(action, "layers"):
        from bpy_extras import anim_utils
        curves = anim_utils.action_get_channelbag_for_slot(action, obj.animation_data.action_slot).fcurves
    else:
        curves = action.fcurves
    return [fc for fc in curves if fc.data_path == LOC_PATH.format("Pelvis")]


@pytest.mark.parametrize("mode", ["inplace", "off"])
def test_in_place_and_off(extension, shipped_engine, mode):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    results, obj = baking.bake_files(bpy.context.scene, [WALK], shipped_engine, "online", baking.NEW,
                                     translation=mode)
    assert results[0].ok and results[0].translation == mode
    curves = _location_curves(obj)
    if mode == "off":
        assert curves == []
    else:
        assert len(curves) == 3
        values = np.array([[k.co[1] for k in fc.keyframe_points] for fc in curves])
        assert np.abs(values).max() == 0.0
    rest = world_heads(obj, ("Pelvis",), 1)
    later = world_heads(obj, ("Pelvis",), 200)
    assert np.linalg.norm((later - rest)[0, :2]) < 0.05


def test_rebaking_replaces_rotations_and_location(extension, shipped_engine):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    res, obj = baking.bake_files(bpy.context.scene, [WALK], shipped_engine, "online", baking.NEW)
    online_end = world_heads(obj, ("Pelvis",), res[0].frame_end)
    res2, _ = baking.bake_files(bpy.context.scene, [WALK], shipped_engine, "offline", obj)
    assert res2[0].action == res[0].action and len(bpy.data.actions) == 1
    offline = ext.gaip_blender.take_solve.solve_take(WALK, shipped_engine, "offline").trans
    end = world_heads(obj, ("Pelvis",), res2[0].frame_end)
    np.testing.assert_allclose(end[0], (REST_OFFSETS[0] + offline[-1]) @ SMPL_TO_BLENDER.T, atol=MM)
    assert np.linalg.norm(end - online_end) > 1e-4                     # the online keys are gone


def test_a_model_without_translation_bakes_in_place_and_says_so_once(extension, tiny_model, tmp_path):  # noqa: F811
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    engine = baking.get_engine(str(tiny_model[0]))
    takes = [write_random_take(tmp_path / f"t{k}.gtake", 60, k) for k in range(2)]
    results, obj = baking.bake_files(bpy.context.scene, takes, engine, "offline", baking.NEW)
    assert [r.translation for r in results] == ["inplace", "inplace"]
    lines = baking.summary_lines(results)
    notes = [ln for ln in lines if ln.startswith("note")]
    assert len(notes) == 1 and "in place" in notes[0]
    assert len(_location_curves(obj)) == 3
