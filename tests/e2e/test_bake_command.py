"""`python -m gaip_blender bake` end to end, in a subprocess (bpy runs inside the command): one bad
file among good ones is reported and skipped, the others are baked and exported to BVH, the exit
status is non-zero, a summary ends the output; baking again into the same .blend replaces Actions."""
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.e2e


def bake(*args):
    return subprocess.run([sys.executable, "-m", "gaip_blender", "bake", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def blend_contents(path):
    with bpy.data.libraries.load(str(path)) as (data_from, _):
        return sorted(data_from.actions), sorted(data_from.objects)


def test_bake_command_skips_a_bad_file_exports_bvh_and_fails_the_run(tiny_model, tmp_path):
    model = tiny_model[0]
    takes = tmp_path / "takes"
    takes.mkdir()
    first = write_random_take(takes / "first.gtake", 80, 3)
    second = write_random_take(takes / "second.gtake", 50, 4)
    bad = takes / "bad.gtake"
    bad.write_bytes(b"\x01" * 64)
    out, bvh = tmp_path / "takes.blend", tmp_path / "bvh"

    res = bake(first, bad, second, "--out", out, "--mode", "online", "--bvh-dir", bvh, "--model", model)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "FAILED" in res.stderr and "bad.gtake" in res.stderr
    assert "summary: 2 of 3 files baked, 1 failed" in res.stdout.splitlines()[-1]
    assert blend_contents(out) == (["first", "second"], ["SMPL"])
    for name, frames in (("first", 80), ("second", 50)):
        text = (bvh / f"{name}.bvh").read_text()
        assert text.startswith("HIERARCHY") and f"Frames: {frames}" in text
        motion = text.split("Frame Time:")[1].splitlines()[1:]
        assert len([ln for ln in motion if ln.strip()]) == frames
    assert not (bvh / "bad.bvh").exists()

    # Again into the same file, onto its armature, from the folder minus the bad file: replaced, not duplicated.
    bad.unlink()
    res = bake(takes, "--out", out, "--armature", "SMPL", "--model", model)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "summary: 2 of 2 files baked" in res.stdout
    assert blend_contents(out) == (["first", "second"], ["SMPL"])


def test_bake_command_refuses_an_unknown_armature_and_writes_nothing(tiny_model, tmp_path):
    take = write_random_take(tmp_path / "one.gtake", 30, 5)
    out = tmp_path / "x.blend"
    res = bake(take, "--out", out, "--armature", "Nope", "--model", tiny_model[0])
    assert res.returncode == 1 and "no armature called 'Nope'" in res.stderr
    assert not out.exists()
