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


def test_the_foot_the_engine_plants_stays_put_in_the_scene(walk_baked, shipped_engine):
    _, solved, heads = walk_baked
    # Blender's feet are the engine's: root translation + its root-relative joints, within 1 mm
    rec = ext.gaip_blender.importers.load_imu_file(WALK)
    sol = shipped_engine.solve(rec.require_calibrated(), rec.acc, rec.valid)
    feet_world = (REST_OFFSETS[0] + sol.trans)[:, None] + sol.joints[:, list(root_motion.FOOT_JOINTS)]
    assert np.abs(heads[:, 1:] - feet_world @ SMPL_TO_BLENDER.T).max() < MM
    # where the engine plants a foot (full contact weight) it stays put: well under the contact speed
    tm = shipped_engine.translation
    side = np.argmax(solved.contact, axis=1)
    locked = root_motion.contact_weight(solved.contact[np.arange(len(side)), side], tm.low, tm.high) >= 1.0
    locked[0] = False
    assert locked.mean() > 0.3, locked.mean()                          # walking: a foot is down most of the time
    rows = np.flatnonzero(locked)
    speed = np.linalg.norm(heads[rows, 1 + side[rows]] - heads[rows - 1, 1 + side[rows]], axis=-1) * solved.fps
    assert speed.max() < root_truth.CONTACT_SPEED, speed.max()
    assert speed.mean() < 0.2 * root_truth.CONTACT_SPEED, speed.mean()
    # with TransPose's plain fusion (foot_weight 1) the planted foot does not move at all
    plain = root_motion.take_translation(sol.contact, np.zeros((len(sol.trans), 3)), sol.joints, solved.fps,
                                         low=tm.low, high=tm.high, foot_weight=1.0)
    feet_plain = (REST_OFFSETS[0] + plain)[:, None] + sol.joints[:, list(root_motion.FOOT_JOINTS)]
    step = np.linalg.norm(feet_plain[rows, side[rows]] - feet_plain[rows - 1, side[rows]], axis=-1)
    assert step.max() < 1e-9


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


def test_retargeting_carries_the_path_scaled_to_the_rig(extension, shipped_engine):
    from gaip_mocap.gaip_blender import retarget_rig as rr
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from test_retarget_rig_blender import build_rig
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    baking, retarget = ext.blender.baking, ext.blender.retarget_apply
    results, src = baking.bake_files(scene, [WALK], shipped_engine, "offline", baking.NEW)
    n = results[0].frames
    local, trans = retarget.smpl_motion_from_armature(src, 1, n)      # what the retarget operator reads
    solved = ext.gaip_blender.take_solve.solve_take(WALK, shipped_engine, "offline")
    assert np.abs(trans - solved.trans).max() < 1e-4
    rig = build_rig(scene.collection, ["mixamorig:" + b for b in rr.MIXAMO], 30.0, scale=0.8, unit=100.0,
                    rng=np.random.default_rng(1))
    _, bmap = rr.detect_preset([b.name for b in rig.data.bones])
    retarget.retarget_onto(rig, local, trans, bmap, "Walk_rig")
    plan = rr.RetargetPlan(bmap, *retarget.read_rest(rig))
    _, pos = forward_kinematics(local, trans)
    hips = []
    for f in (1, n // 2, n):
        scene.frame_set(f)
        ev = rig.evaluated_get(bpy.context.evaluated_depsgraph_get())
        hips.append(np.array(rig.matrix_world @ ev.pose.bones["mixamorig:Hips"].head))
        want = np.array(rig.matrix_world.to_3x3()) @ (plan.scale * plan.frame @ pos[f - 1, 0])
        np.testing.assert_allclose(hips[-1], want, atol=1e-3)
    smpl_travel = np.linalg.norm(pos[-1, 0] - pos[0, 0])
    rig_travel = np.linalg.norm(hips[-1] - hips[0])
    size = plan.scale * np.linalg.norm(np.array(rig.matrix_world.to_3x3())[:, 0])  # rig units -> metres too
    assert smpl_travel > 2.0 and rig_travel == pytest.approx(size * smpl_travel, rel=1e-3)
    assert abs(size - 1.0) > 0.05                                       # the rig's legs differ from SMPL's


def _held_frames(path):
    """(T,2) bool: the frames on which the foot lock holds each foot on its spot (eased in), replayed
    from the unlocked solve's pose, root and contacts."""
    fl = ext.gaip_blender.foot_lock
    rec = ext.gaip_blender.importers.load_imu_file(path)
    free = ext.blender.baking.get_engine(None, foot_lock=False).solve(rec.require_calibrated(), rec.acc, rec.valid)
    feet = fl.free_feet_world(free.pose.astype(np.float64), free.trans)
    state, held = fl.LockState(), np.zeros((len(feet), 2), bool)
    for t in range(len(feet)):
        state.step(feet[t], free.contact[t])
        held[t] = [state.locked[f] and state.age[f] > state.ease_frames for f in range(2)]
    return held


def test_every_foot_the_lock_holds_stands_still_in_the_scene(walk_baked, shipped_engine):
    """Both feet, the one the root fusion cannot plant in double support included: the evaluated foot
    bones do not move while the lock holds them (the lock is on by default)."""
    _, solved, heads = walk_baked
    held = _held_frames(WALK)
    assert held.mean() > 0.3 and (held.all(axis=1)).any()               # a walk: double support too
    step = np.linalg.norm(np.diff(heads[:, 1:], axis=0), axis=-1)         # (T-1,2) per frame, metres
    still = held[1:] & held[:-1]
    assert step[still].max() < MM, step[still].max()
    assert step[~still].mean() > 5 * MM                                   # the others do move


def test_the_foot_lock_setting_reaches_the_keys(extension, shipped_engine):
    """Bake > Foot lock off keys the legs as the pose has them (checked against the engine without it)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert bpy.ops.gaip.import_imu_take(filepath=str(WALK), mode='OFFLINE', target='__NEW__',
                                        foot_lock=False) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    free = ext.gaip_blender.take_solve.solve_take(WALK, ext.blender.baking.get_engine(None, foot_lock=False),
                                                  "offline")
    frames = range(1, len(free) + 1)
    heads = np.array([world_heads(obj, ("Pelvis",) + FEET, f) for f in frames])
    rel = ext.gaip_blender.fk.root_relative_joints
    feet = (REST_OFFSETS[0] + free.trans)[:, None] + rel(free.pose)[:, list(root_motion.FOOT_JOINTS)]
    assert np.abs(heads[:, 1:] - feet @ SMPL_TO_BLENDER.T).max() < MM
    locked = ext.gaip_blender.take_solve.solve_take(WALK, shipped_engine, "offline")
    assert np.abs(rel(locked.pose) - rel(free.pose)).max() > 0.01        # the check can tell them apart


def test_the_sensor_anchoring_setting_reaches_the_keys(extension, shipped_engine):
    """Bake > Sensor anchoring 0 keys the network's own forearms and shins: the wrists and ankles Blender
    evaluates are those of the engine without anchoring; by default (1) they sit where the sensors put the
    bones instead, which is closer to what the sensors measure."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert bpy.ops.gaip.import_imu_take(filepath=str(WALK), mode='OFFLINE', target='__NEW__',
                                        anchoring=0.0) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    solve_take = ext.gaip_blender.take_solve.solve_take
    plain = solve_take(WALK, ext.blender.baking.get_engine(None, anchor=0.0), "offline")
    names, joints = ("L_Wrist", "R_Wrist", "L_Ankle", "R_Ankle"), [20, 21, 7, 8]
    heads = np.array([world_heads(obj, names, f) for f in range(1, len(plain) + 1)])
    rel = ext.gaip_blender.fk.root_relative_joints
    want = (REST_OFFSETS[0] + plain.trans)[:, None] + rel(plain.pose)[:, joints]
    assert np.abs(heads - want @ SMPL_TO_BLENDER.T).max() < MM
    anchored = solve_take(WALK, shipped_engine, "offline")
    assert np.abs(rel(anchored.pose)[:, joints] - rel(plain.pose)[:, joints]).max() > 0.01
    ori = ext.gaip_blender.importers.load_imu_file(WALK).require_calibrated()
    fk = ext.gaip_blender.fk.forward_kinematics
    geodesic = ext.gaip_blender.rotations.geodesic_angle

    def off(pose):
        glob, _ = fk(pose.astype(np.float64))
        return np.degrees(geodesic(glob[:, [18, 19, 4, 5, 15]], np.asarray(ori[:, :5], np.float64))).mean()

    assert off(anchored.pose) < 0.5 * off(plain.pose)


def test_the_mirror_mean_setting_reaches_the_keys(extension, shipped_engine):
    """Bake > Mirror mean off keys the one-pass solve; on (the default) the mean with the mirrored take's: the
    joints Blender evaluates are those of the engine with the same setting."""
    solve_take = ext.gaip_blender.take_solve.solve_take
    rel = ext.gaip_blender.fk.root_relative_joints
    names, joints = ("L_Wrist", "R_Wrist", "L_Ankle", "R_Ankle", "Head"), [20, 21, 7, 8, 15]
    solved = {}
    for mirror in (False, True):
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        assert bpy.ops.gaip.import_imu_take(filepath=str(WALK), mode='OFFLINE', target='__NEW__',
                                            mirror=mirror) == {'FINISHED'}
        obj = bpy.context.view_layer.objects.active
        sol = solved[mirror] = solve_take(WALK, ext.blender.baking.get_engine(None, mirror=mirror), "offline")
        heads = np.array([world_heads(obj, names, f) for f in range(1, len(sol) + 1)])
        want = (REST_OFFSETS[0] + sol.trans)[:, None] + rel(sol.pose)[:, joints]
        assert np.abs(heads - want @ SMPL_TO_BLENDER.T).max() < MM
    assert shipped_engine.mirror   # the default
    assert np.abs(rel(solved[True].pose) - rel(solved[False].pose)).max() > 0.005   # the check can tell them apart
