"""write_pose_action: bulk keys, read-back, atomic replace, keeping the user's data, clear errors."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402

ext = load_extension_package()
kf = ext.blender.keyframing
InputError = ext.gaip_blender.errors.InputError
pytestmark = pytest.mark.blender


def unit_quats(rng, t):
    q = rng.normal(size=(t, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@pytest.fixture
def arm(extension, empty_scene):
    return ext.blender.armature.build_smpl_armature(empty_scene.collection, "Arm", "smpl")


def test_keys_read_back_exactly_and_bones_switch_to_quaternions(arm):
    rng = np.random.default_rng(0)
    frames = np.arange(1, 31, dtype=float)
    quats = {"L_Knee": unit_quats(rng, 30), "Pelvis": unit_quats(rng, 30)}
    arm.pose.bones["L_Knee"].rotation_mode = 'XYZ'
    loc = rng.normal(size=(30, 3))
    action = kf.write_pose_action(arm, "Take", quats, frames, root_locations=loc)
    assert arm.animation_data.action == action and action.name == "Take"
    assert arm.pose.bones["L_Knee"].rotation_mode == 'QUATERNION'
    back = kf.action_bone_quats(action, quats, frames, arm)
    for name in quats:
        assert np.abs(back[name] - quats[name]).max() < 1e-6
    bpy.context.scene.frame_set(17)
    assert np.abs(np.array(arm.pose.bones["Pelvis"].location) - loc[16]).max() < 1e-6
    # LINEAR keys: half-way between two frames is the mean of the two keys.
    back_mid = kf.action_bone_quats(action, ["L_Knee"], [1.5], arm)["L_Knee"][0]
    assert np.allclose(back_mid, quats["L_Knee"][:2].mean(0), atol=1e-6)


def test_rewriting_replaces_instead_of_duplicating(arm, empty_scene):
    rng = np.random.default_rng(1)
    frames = np.arange(10, dtype=float)
    first = kf.write_pose_action(arm, "Take", {"Head": unit_quats(rng, 10)}, frames)
    first.use_fake_user = True
    other = ext.blender.armature.build_smpl_armature(empty_scene.collection, "Other", "smpl")
    other.animation_data_create().action = first  # a second user of the old action
    new_q = unit_quats(rng, 10)
    second = kf.write_pose_action(arm, "Take", {"Head": new_q}, frames)
    assert [a.name for a in bpy.data.actions] == ["Take"]
    assert second.use_fake_user and other.animation_data.action == second
    assert np.abs(kf.action_bone_quats(second, ["Head"], frames, arm)["Head"] - new_q).max() < 1e-6


def test_replace_false_keeps_the_existing_action(arm):
    rng = np.random.default_rng(2)
    frames = np.arange(5, dtype=float)
    old_q = unit_quats(rng, 5)
    old = kf.write_pose_action(arm, "Take", {"Head": old_q}, frames)
    new = kf.write_pose_action(arm, "Take", {"Head": unit_quats(rng, 5)}, frames, replace=False)
    assert old.name == "Take" and new.name != "Take" and len(bpy.data.actions) == 2
    assert old.use_fake_user  # no longer assigned, so it is kept alive rather than purged on save
    back = kf.action_bone_quats(old, ["Head"], frames, None)
    assert np.abs(back["Head"] - old_q).max() < 1e-6


def test_a_failure_half_way_leaves_the_old_action_untouched(arm, monkeypatch):
    rng = np.random.default_rng(3)
    frames = np.arange(8, dtype=float)
    old_q = unit_quats(rng, 8)
    old = kf.write_pose_action(arm, "Take", {"Head": old_q}, frames)
    calls = []
    real = kf._CurveWriter.curve

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 6:
            raise RuntimeError("disk full")
        return real(self, *args)

    monkeypatch.setattr(kf._CurveWriter, "curve", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        kf.write_pose_action(arm, "Take", {"Head": unit_quats(rng, 8), "Neck": unit_quats(rng, 8)}, frames)
    assert [a.name for a in bpy.data.actions] == ["Take"] and arm.animation_data.action == old
    assert np.abs(kf.action_bone_quats(old, ["Head"], frames, arm)["Head"] - old_q).max() < 1e-6


@pytest.mark.parametrize("kwargs, match", [
    (dict(bone_quats={"Nope": np.ones((4, 4))}), "no bone 'Nope'"),
    (dict(bone_quats={"Head": np.ones((3, 4))}), r"must be \(4, 4\)"),
    (dict(bone_quats={"Head": np.array([[1, 0, 0, 0]] * 2 + [[np.nan, 0, 0, 0]] * 2)}), "frame 2"),
    (dict(frames=[0, 1, 1, 2]), "strictly increasing"),
    (dict(root_locations=np.zeros((4, 2))), r"root_locations must be \(4, 3\)"),
])
def test_bad_input_is_rejected_before_anything_changes(arm, kwargs, match):
    args = dict(bone_quats={"Head": np.tile([1.0, 0, 0, 0], (4, 1))}, frames=[0, 1, 2, 3])
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        kf.write_pose_action(arm, "Bad", **args)
    assert "Bad" not in bpy.data.actions


class _FakeKeys:
    def __init__(self):
        self.values, self.n = {}, 0

    def add(self, n):
        self.n = n

    def foreach_set(self, attr, values):
        self.values[attr] = np.array(values)


def test_legacy_fcurves_path_is_used_without_slots(arm, monkeypatch):
    """Blender 4.2/4.3 have no slots: curves go through action.fcurves.new(..., action_group=)."""
    made = []

    class FakeCurve:
        def __init__(self, path, index, group):
            self.path, self.index, self.group, self.keyframe_points = path, index, group, _FakeKeys()
            self.updated = False

        def update(self):
            self.updated = True

    class FakeCurves:
        def new(self, data_path, index=0, action_group=""):
            made.append(FakeCurve(data_path, index, action_group))
            return made[-1]

    class FakeAction:
        def __init__(self):
            self.fcurves, self.id_root = FakeCurves(), None

    monkeypatch.setattr(kf, "_is_slotted", lambda action: False)
    action = FakeAction()
    writer = kf._CurveWriter(action, arm)
    writer.curve('pose.bones["Head"].rotation_quaternion', 2, "Head", [1.0, 2.0], [0.5, 0.25], 'CONSTANT')
    assert action.id_root == 'OBJECT' and writer.slot is None
    (c,) = made
    assert (c.path, c.index, c.group, c.updated) == ('pose.bones["Head"].rotation_quaternion', 2, "Head", True)
    assert c.keyframe_points.n == 2 and np.allclose(c.keyframe_points.values["co"], [1.0, 0.5, 2.0, 0.25])
    assert list(c.keyframe_points.values["interpolation"]) == [0, 0]  # CONSTANT
