"""Baking IMU takes to Actions (blender/baking.py, the import and batch operators), with the tiny
ONNX model of tests/onnx_fixture.py: poses Blender evaluates equal the engine's output mapped through
the armature conversion, joint positions equal numpy FK, re-baking replaces, failures change nothing."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401
from gaip_mocap.gaip_blender import blender_space  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402
from gaip_mocap.gaip_blender.rotations import quat_conjugate, quat_multiply  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import scheme_names  # noqa: E402
from blender_support import draw_recorded, world_heads  # noqa: E402

ext = load_extension_package()
pytestmark = pytest.mark.blender
ANGLE_TOL = 1e-4  # rad
POS_TOL = 1e-4  # m


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("takes")
    good = [write_random_take(folder / "walk.gtake", 150, 1), write_random_take(folder / "jump.gtake", 90, 2)]
    bad = folder / "broken.gtake"
    bad.write_bytes(b"not a take" * 20)
    return folder, good, bad


@pytest.fixture
def model(extension, tiny_model):
    return str(tiny_model[0])


def engine_for(model):
    return ext.blender.baking.get_engine(model)


def expected_solution(model, path, mode):
    return ext.gaip_blender.take_solve.solve_take(path, engine_for(model), mode)


def evaluated_quats(obj, names):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return np.array([np.array(ev.pose.bones[n].rotation_quaternion) for n in names])


def quat_angle(a, b):
    """Rotation angle between quaternions, via atan2 (arccos of a dot product near 1 loses ~1e-4 rad)."""
    rel = quat_multiply(quat_conjugate(a / np.linalg.norm(a, axis=-1, keepdims=True)),
                        b / np.linalg.norm(b, axis=-1, keepdims=True))
    return 2 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))


def bake(path, model, mode='OFFLINE', target='__NEW__'):
    return bpy.ops.gaip.import_imu_take(filepath=str(path), mode=mode, target=target, model_path=model)


def check_against_engine(obj, sol, frames):
    amap = ext.blender.armature.ArmatureMap(obj)
    want_quats, _ = amap.convert(sol.pose.astype(np.float64))
    _, want_pos = forward_kinematics(sol.pose.astype(np.float64))
    worst_angle = worst_pos = 0.0
    for t in frames:
        bpy.context.scene.frame_set(1 + int(t))
        got = evaluated_quats(obj, amap.names)
        want = np.array([want_quats[n][t] for n in amap.names])
        worst_angle = max(worst_angle, quat_angle(got, want).max())
        worst_pos = max(worst_pos, np.abs(world_heads(obj, amap.names)
                                          - blender_space.smpl_to_blender(want_pos[t])).max())
    assert worst_angle < ANGLE_TOL, f"worst bone angle {worst_angle:.2e} rad"
    assert worst_pos < POS_TOL, f"worst joint position error {worst_pos:.2e} m"


@pytest.mark.parametrize("mode", ["OFFLINE", "ONLINE"])
def test_baked_poses_equal_engine_output_and_fk(empty_scene, takes, model, mode):
    _, (walk, _), _ = takes
    assert bake(walk, model, mode) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert obj.type == 'ARMATURE' and obj.animation_data.action.name == "walk"
    assert (empty_scene.frame_start, empty_scene.frame_end, empty_scene.render.fps) == (1, 150, 60)
    assert obj.animation_data.action["gaip_mode"] == mode.lower()
    sol = expected_solution(model, walk, mode.lower())
    check_against_engine(obj, sol, np.linspace(0, 149, 12).astype(int))


def test_online_and_offline_differ_and_rebaking_replaces_the_action(empty_scene, takes, model):
    _, (walk, _), _ = takes
    assert bake(walk, model, 'OFFLINE') == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    first = obj.animation_data.action
    assert bake(walk, model, 'ONLINE', target=obj.name) == {'FINISHED'}
    assert [a.name for a in bpy.data.actions] == ["walk"]
    assert len([o for o in bpy.data.objects if o.type == 'ARMATURE']) == 1
    action = obj.animation_data.action
    assert action["gaip_mode"] == "online"
    offline = expected_solution(model, walk, "offline").pose
    online = expected_solution(model, walk, "online").pose
    assert np.abs(offline - online).max() > 1e-3  # the check below can tell the two apart
    check_against_engine(obj, expected_solution(model, walk, "online"), [0, 3, 70, 149])
    del first


@pytest.mark.parametrize("mode", ["OFFLINE", "ONLINE"])
def test_the_smoothing_setting_reaches_the_keys(empty_scene, takes, model, mode):
    """Bake > Smoothing: 0 keys the network's raw output, the default the smoothed one (both checked
    bone by bone and joint by joint against the engine with that setting)."""
    _, (walk, _), _ = takes
    solve = ext.gaip_blender.take_solve.solve_take
    raw = solve(walk, ext.blender.baking.get_engine(model, smooth=0), mode.lower())
    smoothed = expected_solution(model, walk, mode.lower())
    assert np.abs(raw.pose - smoothed.pose).max() > 1e-3  # the checks below can tell the two apart
    assert bpy.ops.gaip.import_imu_take(filepath=str(walk), mode=mode, target='__NEW__', model_path=model,
                                        smoothing=0.0) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    check_against_engine(obj, raw, [0, 2, 75, 149])
    assert bake(walk, model, mode, target=obj.name) == {'FINISHED'}  # the default: smoothed
    check_against_engine(obj, smoothed, [0, 2, 75, 149])


def test_a_bad_file_changes_nothing(empty_scene, takes, model, tmp_path):
    _, (walk, _), _ = takes
    assert bake(walk, model) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    action = obj.animation_data.action
    before = ext.blender.keyframing.action_bone_quats(action, ["L_Knee", "Head"], [1, 50, 150], obj)
    fake = tmp_path / "walk.gtake"  # same take name, unreadable
    fake.write_bytes(b"\x00" * 300)
    with pytest.raises(RuntimeError, match="bad magic"):  # an ERROR report raises when called from Python
        bake(fake, model, target=obj.name)
    assert [a.name for a in bpy.data.actions] == ["walk"] and obj.animation_data.action == action
    after = ext.blender.keyframing.action_bone_quats(action, ["L_Knee", "Head"], [1, 50, 150], obj)
    assert all(np.array_equal(before[n], after[n]) for n in before)


def test_a_failure_while_keying_leaves_the_old_action(empty_scene, takes, model, monkeypatch):
    _, (walk, _), _ = takes
    assert bake(walk, model) == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    action = obj.animation_data.action
    before = ext.blender.keyframing.action_bone_quats(action, ["R_Elbow"], [1, 99], obj)
    kf = ext.blender.keyframing
    real, calls = kf._CurveWriter.curve, []

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 40:
            raise RuntimeError("out of memory")
        return real(self, *args)

    monkeypatch.setattr(kf._CurveWriter, "curve", failing)
    with pytest.raises(RuntimeError, match="out of memory"):
        bake(walk, model, 'ONLINE', target=obj.name)
    assert len(calls) == 40  # it did fail half-way through the curves
    assert [a.name for a in bpy.data.actions] == ["walk"] and obj.animation_data.action == action
    assert action["gaip_mode"] == "offline"
    after = ext.blender.keyframing.action_bone_quats(action, ["R_Elbow"], [1, 99], obj)
    assert np.array_equal(before["R_Elbow"], after["R_Elbow"])


def test_no_armature_is_created_when_every_file_fails(empty_scene, takes, model):
    _, _, bad = takes
    with pytest.raises(RuntimeError, match="broken.gtake: not a GAIP take"):
        bake(bad, model)
    assert not [o for o in bpy.data.objects if o.type == 'ARMATURE'] and not bpy.data.actions


def test_batch_folder_with_a_bad_file_bakes_the_rest_and_exports_bvh(empty_scene, takes, model, tmp_path):
    folder, good, bad = takes
    res = bpy.ops.gaip.batch_bake_folder(directory=str(folder), mode='OFFLINE', target='__NEW__',
                                         model_path=model, export_bvh=True, bvh_directory=str(tmp_path))
    assert res == {'FINISHED'}
    assert sorted(a.name for a in bpy.data.actions) == ["jump", "walk"]
    assert all(a.use_fake_user for a in bpy.data.actions)  # the unassigned take survives a save
    assert empty_scene.frame_end == 150  # the longest take
    for take, frames in (("walk", 150), ("jump", 90)):
        text = (tmp_path / f"{take}.bvh").read_text()
        assert text.startswith("HIERARCHY") and f"Frames: {frames}" in text
        assert all(f"JOINT {n}" in text for n in scheme_names("smpl")[1:])
    assert not (tmp_path / "broken.bvh").exists()


def test_menu_entry_and_panel_section(extension):
    import_menu = bpy.types.TOPBAR_MT_file_import
    assert ext.operators.bake.menu_func_import in import_menu._dyn_ui_initialize()
    calls = draw_recorded(bpy.types.GAIP_PT_bake, bpy.context)
    ops = [c[1][0] for c in calls if c[0] == "operator"]
    assert ops.count("gaip.import_imu_take") == 2 and "gaip.batch_bake_folder" in ops
    mode = bpy.ops.gaip.import_imu_take.get_rna_type().properties["mode"]
    assert [i.name for i in mode.enum_items] == ["Offline (bidirectional, best quality)",
                                                "Online (live-equivalent)"]


def test_several_selected_files_become_one_action_each_on_one_armature(empty_scene, takes, model):
    folder, good, bad = takes
    res = bpy.ops.gaip.import_imu_take(directory=str(folder), files=[{"name": p.name} for p in good],
                                       mode='ONLINE', target='__NEW__', model_path=model)
    assert res == {'FINISHED'}
    assert sorted(a.name for a in bpy.data.actions) == ["jump", "walk"]
    assert [o.name for o in bpy.data.objects if o.type == 'ARMATURE'] == ["SMPL"]
    assert bpy.data.objects["SMPL"].animation_data.action.name == "jump"  # the last one selected


def test_same_named_files_in_one_batch_keep_their_own_actions(empty_scene, model, tmp_path):
    for sub, seed in (("day1", 1), ("day2", 2)):
        (tmp_path / sub).mkdir()
        write_random_take(tmp_path / sub / "warmup.gtake", 40, seed)
    assert bpy.ops.gaip.batch_bake_folder(directory=str(tmp_path), target='__NEW__', model_path=model) == {'FINISHED'}
    assert sorted(a.name for a in bpy.data.actions) == ["warmup", "warmup_2"]
    assert bpy.data.actions["warmup"]["gaip_source"].endswith("day1/warmup.gtake")
