"""Writers of one .blend never lose each other's takes: concurrent `bake` runs, a bake that opened the file
before another saved it, the batch-bake operator beside a headless bake, a lock held too long, and files
that are not (or not yet) a .blend. Every bake runs the real command in its own process.

Rerun the long trial: GAIP_CONCURRENT_TRIALS=20 .venv/bin/python -m pytest tests/blender/test_concurrent_bakes.py
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401

from gaip_mocap.gaip_blender.errors import GaipError  # noqa: E402
from gaip_mocap.gaip_blender.file_lock import file_lock  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TRIALS = int(os.environ.get("GAIP_CONCURRENT_TRIALS", "2"))
pytestmark = pytest.mark.blender


def bake_cmd(take, out, model, *extra):
    return [sys.executable, "-m", "gaip_blender", "bake", str(take), "--out", str(out), "--model", str(model),
            *map(str, extra)]


def run_bake(*args, **kw):
    return subprocess.run(bake_cmd(*args, **kw), cwd=ROOT, capture_output=True, text=True, timeout=300)


def contents(path):
    """(actions, objects) stored in a .blend, read from a copy (Blender refuses to read its open file)."""
    copy = Path(path).with_name(f"read-{Path(path).name}")
    shutil.copyfile(path, copy)
    try:
        with bpy.data.libraries.load(str(copy)) as (src, _):
            return sorted(src.actions), sorted(src.objects)
    finally:
        copy.unlink()


def test_concurrent_bakes_into_one_blend_keep_every_action(tiny_model, tmp_path):
    model = tiny_model[0]
    for trial in range(TRIALS):
        out = tmp_path / f"trial{trial}.blend"
        takes = [write_random_take(tmp_path / f"t{trial}_{k}.gtake", 40, 10 * trial + k) for k in range(3)]
        procs = [subprocess.Popen(bake_cmd(t, out, model), cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for t in takes]
        outputs = [p.communicate(timeout=300) for p in procs]
        for p, (o, e) in zip(procs, outputs):
            assert p.returncode == 0, o + e
            assert "wrote" in o
        actions, objects = contents(out)
        assert actions == sorted(t.stem for t in takes), f"trial {trial}: {actions}"
        assert len(objects) == 3  # each run's new armature, none replaced by another's


def test_a_bake_that_read_the_file_before_another_saved_keeps_both(extension, tiny_model, tmp_path):
    from gaip_mocap.blender import baking, blend_file
    model = tiny_model[0]
    out = tmp_path / "shared.blend"
    res = run_bake(write_random_take(tmp_path / "first.gtake", 30, 1), out, model)
    assert res.returncode == 0, res.stdout + res.stderr
    synced = blend_file.open_blend(out)                      # this session reads the file ...
    res = run_bake(write_random_take(tmp_path / "other.gtake", 30, 2), out, model)
    assert res.returncode == 0, res.stdout + res.stderr      # ... another process saves into it ...
    engine = baking.get_engine(str(model))
    results, _ = baking.bake_files(bpy.context.scene, [write_random_take(tmp_path / "mine.gtake", 30, 3)], engine)
    assert results[0].ok
    report = blend_file.save_merged(out, synced)             # ... and this save keeps its take
    assert report.appended["actions"] == ["other"]
    assert contents(out)[0] == ["first", "mine", "other"]
    # the merged take is the one the other process wrote, not a copy of ours
    assert bpy.data.actions["other"]["gaip_source"].endswith("other.gtake")


def test_batch_bake_operator_beside_a_headless_bake(extension, tiny_model, tmp_path):
    model = tiny_model[0]
    out = tmp_path / "scene.blend"
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out))           # the animator's file, open in this session
    res = run_bake(write_random_take(tmp_path / "headless.gtake", 30, 4), out, model)
    assert res.returncode == 0, res.stdout + res.stderr      # a headless bake adds to it meanwhile
    folder = tmp_path / "batch"
    folder.mkdir()
    write_random_take(folder / "ui_a.gtake", 30, 5)
    write_random_take(folder / "ui_b.gtake", 30, 6)
    assert bpy.ops.gaip.batch_bake_folder(directory=str(folder), model_path=str(model),
                                          save_blend=True) == {'FINISHED'}
    assert contents(out)[0] == ["headless", "ui_a", "ui_b"]
    # and a headless bake after the operator's save keeps the operator's takes
    res = run_bake(write_random_take(tmp_path / "later.gtake", 30, 7), out, model)
    assert res.returncode == 0, res.stdout + res.stderr
    assert contents(out)[0] == ["headless", "later", "ui_a", "ui_b"]


def test_a_lock_held_too_long_keeps_the_takes_beside_the_file(tiny_model, tmp_path):
    out = tmp_path / "busy.blend"
    take = write_random_take(tmp_path / "waited.gtake", 30, 8)
    with file_lock(out):
        res = run_bake(take, out, tiny_model[0], "--lock-timeout", 0.5)
    assert res.returncode == 1
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "busy.blend" in err[0] and "Traceback" not in res.stderr, res.stderr
    assert not out.exists()
    # nothing baked is lost: a file was named (here the open took too long, so nothing was baked yet) or kept
    side = list(tmp_path.glob("busy.unsaved-*.blend"))
    assert "held busy.blend.lock" in err[0] and (not side or contents(side[0])[0] == ["waited"])


def test_save_under_a_held_lock_writes_a_side_file_and_says_where(extension, tiny_model, tmp_path):
    from gaip_mocap.blender import baking, blend_file
    out = tmp_path / "held.blend"
    synced = blend_file.open_blend(out)
    results, _ = baking.bake_files(bpy.context.scene, [write_random_take(tmp_path / "kept.gtake", 30, 9)],
                                   baking.get_engine(str(tiny_model[0])))
    with file_lock(out):
        with pytest.raises(GaipError, match=r"saved in .*held\.unsaved-.*\.blend") as info:
            blend_file.save_merged(out, synced, timeout=0.3)
    side = Path(str(info.value).rsplit(" ", 1)[-1])
    assert side.is_file() and contents(side)[0] == ["kept"] and not out.exists()


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_an_unreadable_out_file_is_one_line_and_left_unchanged(tiny_model, tmp_path, damage):
    out = tmp_path / "bad.blend"
    take = write_random_take(tmp_path / "t.gtake", 30, 10)
    if damage == "garbage":
        out.write_bytes(os.urandom(4096))
    else:
        assert run_bake(take, out, tiny_model[0]).returncode == 0
        out.write_bytes(out.read_bytes()[:2000])
    before = out.read_bytes()
    res = run_bake(take, out, tiny_model[0])
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "bad.blend" in err[0] and "left unchanged" in err[0], res.stderr
    assert out.read_bytes() == before


def test_an_unwritable_destination_fails_before_any_work(tiny_model, tmp_path):
    take = write_random_take(tmp_path / "t.gtake", 30, 11)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    res = run_bake(take, blocker / "x.blend", tiny_model[0])
    assert res.returncode == 1 and "is not a folder" in res.stderr and "[1/1]" not in res.stdout, res.stderr
    if os.geteuid() != 0:  # root may write into read-only folders
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o500)
        try:
            res = run_bake(take, folder / "x.blend", tiny_model[0])
        finally:
            folder.chmod(0o700)
        assert res.returncode == 1 and "not writable" in res.stderr and "[1/1]" not in res.stdout
