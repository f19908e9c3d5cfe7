"""Re-baking, batch baking and cancelling a bake never destroy an existing Action or take: the last
good version survives any failure (keyframing.write_pose_action, baking.bake_files, the bake command).

Failures tried: a file that cannot be read, a solver that crashes, a write that fails half-way, a
cancel (KeyboardInterrupt: Ctrl-C in the command, Esc while Blender runs Python) during the key
writing and between the files of a batch, and a save that fails. After each: every Action that
existed is still there with the same keys and users, no temporary Action is left behind, every input
take is byte-identical, and an existing .blend is unchanged.
"""
import hashlib
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401

ext = load_extension_package()
pytestmark = pytest.mark.blender
BONES = ["L_Knee", "R_Elbow", "Head"]
FRAMES = [1, 20, 40]


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def setup(extension, tiny_model, empty_scene, tmp_path):
    """Three takes baked once (offline) onto one armature; an NLA strip on a second armature uses one
    of the Actions, as an animator's scene would."""
    baking = ext.blender.baking
    engine = baking.get_engine(str(tiny_model[0]))
    takes = [write_random_take(tmp_path / f"{name}.gtake", 45 + 5 * k, k) for k, name in enumerate(["walk", "jump", "spin"])]
    results, obj = baking.bake_files(empty_scene, takes, engine, "offline")
    assert all(r.ok for r in results)
    other = baking.new_armature(empty_scene, name="Other")
    track = other.animation_data_create().nla_tracks.new()
    strip = track.strips.new("jump strip", 1, bpy.data.actions["jump"])
    return types.SimpleNamespace(baking=baking, engine=engine, takes=takes, obj=obj, other=other, strip=strip,
                                 scene=empty_scene, tmp=tmp_path)


def snapshot(obj):
    """{action name: (keys of BONES at FRAMES, users, gaip_mode)} of every Action, plus take digests."""
    kf = ext.blender.keyframing
    out = {}
    for a in bpy.data.actions:
        slot_obj = obj if obj.animation_data and obj.animation_data.action == a else None
        keys = kf.action_bone_quats(a, BONES, FRAMES, slot_obj)
        out[a.name] = (np.stack([keys[b] for b in BONES]), a.users, a.get("gaip_mode"))
    return out


def assert_unchanged(before, after, names=None):
    names = before.keys() if names is None else names
    for n in names:
        assert n in after, f"Action {n!r} was destroyed"
        np.testing.assert_array_equal(before[n][0], after[n][0], err_msg=f"Action {n!r} changed")
        assert before[n][2] == after[n][2]
    assert not [a.name for a in bpy.data.actions if "gaip_tmp" in a.name], "a temporary Action was left behind"


def test_rebake_replaces_in_place_and_keeps_every_user(setup):
    s = setup
    before = snapshot(s.obj)
    results, _ = s.baking.bake_files(s.scene, s.takes[1:2], s.engine, "online", target=s.obj)
    assert results[0].ok
    after = snapshot(s.obj)
    assert sorted(after) == sorted(before)  # replaced, not duplicated (".001")
    assert after["jump"][2] == "online" and not np.array_equal(before["jump"][0], after["jump"][0])
    assert_unchanged(before, after, ["walk", "spin"])
    assert s.strip.action == bpy.data.actions["jump"]  # the NLA strip follows the new version


def test_batch_with_failing_files_keeps_their_last_good_actions(setup, monkeypatch):
    s = setup
    before = snapshot(s.obj)
    hashes = [digest(p) for p in s.takes]
    broken = s.tmp / "broken"
    broken.mkdir()
    bad_walk = broken / "walk.gtake"
    bad_walk.write_bytes(s.takes[0].read_bytes()[:40])  # a truncated header: unreadable
    missing = broken / "gone.gtake"
    real_solve = s.baking.solve_take

    def solve(path, engine, mode):
        if path.name == "spin.gtake":
            raise RuntimeError("onnxruntime: bad allocation")  # a crash inside the solver
        return real_solve(path, engine, mode)

    monkeypatch.setattr(s.baking, "solve_take", solve)
    results, _ = s.baking.bake_files(s.scene, [bad_walk, s.takes[1], s.takes[2], missing], s.engine, "online",
                                     target=s.obj)
    assert [r.ok for r in results] == [False, True, False, False]
    assert "internal error" in results[2].error and str(missing) in results[3].error
    after = snapshot(s.obj)
    assert_unchanged(before, after, ["walk", "spin"])
    assert after["jump"][2] == "online"
    assert [digest(p) for p in s.takes] == hashes


def test_failure_half_way_through_the_keys_keeps_the_old_action(setup, monkeypatch):
    s = setup
    kf = ext.blender.keyframing
    before = snapshot(s.obj)
    real, calls = kf._CurveWriter.curve, []

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 30:
            raise MemoryError("out of memory while keying")
        return real(self, *args)

    monkeypatch.setattr(kf._CurveWriter, "curve", failing)
    results, _ = s.baking.bake_files(s.scene, s.takes[1:2], s.engine, "online", target=s.obj)
    assert not results[0].ok and "MemoryError" in results[0].error and len(calls) == 30
    assert_unchanged(before, snapshot(s.obj))
    assert s.strip.action == bpy.data.actions["jump"]


def test_cancel_while_writing_keys_keeps_the_old_action_and_leaves_nothing(setup, monkeypatch):
    """A KeyboardInterrupt is not an Exception: the writer must still clean up its fresh Action."""
    s = setup
    kf = ext.blender.keyframing
    before = snapshot(s.obj)
    n_actions = len(bpy.data.actions)
    real, calls = kf._CurveWriter.curve, []

    def cancelled(self, *args):
        calls.append(1)
        if len(calls) == 25:
            raise KeyboardInterrupt
        return real(self, *args)

    monkeypatch.setattr(kf._CurveWriter, "curve", cancelled)
    with pytest.raises(KeyboardInterrupt):
        s.baking.bake_files(s.scene, s.takes, s.engine, "online", target=s.obj)
    assert len(bpy.data.actions) == n_actions
    assert_unchanged(before, snapshot(s.obj))
    assert s.obj.animation_data.action.name in before


def test_cancel_between_files_keeps_the_rest(setup):
    s = setup
    before = snapshot(s.obj)

    def progress(i, n, path):
        if i == 1:
            raise KeyboardInterrupt  # Esc / Ctrl-C after the first file

    with pytest.raises(KeyboardInterrupt):
        s.baking.bake_files(s.scene, s.takes, s.engine, "online", target=s.obj, progress=progress)
    after = snapshot(s.obj)
    assert after["walk"][2] == "online"  # the file done before the cancel is kept
    assert_unchanged(before, after, ["jump", "spin"])


def test_invalid_keys_change_nothing(setup):
    s = setup
    kf = ext.blender.keyframing
    before = snapshot(s.obj)
    q = np.tile([1.0, 0, 0, 0], (10, 1))
    q[4] = np.nan
    with pytest.raises(ext.gaip_blender.errors.InputError, match="frame 4"):
        kf.write_pose_action(s.obj, "walk", {"L_Knee": q}, np.arange(10) + 1.0)
    assert_unchanged(before, snapshot(s.obj))


def _half_a_file_then_no_space(filepath):
    """What a save on a full disk does: part of the file is written, then it fails."""
    with open(filepath, "wb") as f:
        f.write(b"BLENDER-v500" + b"\0" * 1000)
    raise RuntimeError("Error: cannot write: No space left on device")


def test_bake_command_never_damages_an_existing_blend(setup, monkeypatch, tmp_path, capsys):
    """The command writes the .blend atomically: a failed save or a cancel leaves the old file as it was."""
    from gaip_mocap.blender import blend_file
    from gaip_mocap.devtools.commands import bake as bake_cmd
    from gaip_mocap.devtools import bpy_process as blender_layer

    s = setup
    out = tmp_path / "takes.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(out), copy=True)
    good = digest(out)
    args = types.SimpleNamespace(inputs=[s.takes[0]], out=out, mode="online", armature="SMPL", bvh_dir=None,
                                 model=None, scheme="smpl", threads=1)
    cli_baking = blender_layer.load_extension().blender.baking
    monkeypatch.setattr(cli_baking, "get_engine", lambda *a, **k: s.engine)
    monkeypatch.setattr(blend_file, "_save_copy", _half_a_file_then_no_space)
    assert bake_cmd.run(args) == 1
    err = capsys.readouterr().err
    assert f"error: {out}: could not write the .blend (cannot write: No space left on device)" in err
    assert "existing file is unchanged" in err and "Traceback" not in err
    assert digest(out) == good
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".blend") == ["takes.blend"]  # no temp file

    monkeypatch.undo()
    monkeypatch.setattr(cli_baking, "get_engine", lambda *a, **k: s.engine)
    monkeypatch.setattr(cli_baking, "solve_take", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C: __main__ turns it into exit status 130
        bake_cmd.run(args)
    assert digest(out) == good
