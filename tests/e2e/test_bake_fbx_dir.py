"""`python -m gaip_blender bake ... --fbx-dir DIR` exports every baked take to DIR/<take>.fbx through
Blender's FBX exporter; read back, the joints follow the baked Action of the saved .blend. A file
that fails to bake gets no FBX and fails the run."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401
from gaip_mocap.gaip_blender.skeleton import scheme_names  # noqa: E402
from blender_support import import_back, world_heads  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.e2e


def test_bake_exports_each_take_to_fbx(tiny_model, tmp_path):
    takes = tmp_path / "takes"
    takes.mkdir()
    first = write_random_take(takes / "first.gtake", 40, 5)
    bad = takes / "bad.gtake"
    bad.write_bytes(b"\x02" * 64)
    out, fbx = tmp_path / "takes.blend", tmp_path / "fbx"
    res = subprocess.run([sys.executable, "-m", "gaip_blender", "bake", str(first), str(bad), "--out", str(out),
                          "--fbx-dir", str(fbx), "--model", str(tiny_model[0])],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 1, res.stdout + res.stderr  # bad.gtake failed
    assert f"fbx     {first} -> {fbx / 'first.fbx'}" in res.stdout
    assert sorted(p.name for p in fbx.iterdir()) == ["first.fbx"]

    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    obj = bpy.data.objects["SMPL"]
    obj.animation_data.action = bpy.data.actions["first"]
    names = scheme_names("smpl")
    want = {f: world_heads(obj, names, f) for f in (1, 20, 40)}
    back, _ = import_back(fbx / "first.fbx")
    for f, w in want.items():
        assert np.abs(world_heads(back, names, f) - w).max() < 1e-3, f
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def test_fbx_dir_alone_keeps_the_exit_status_zero(tiny_model, tmp_path):
    first = write_random_take(tmp_path / "only.gtake", 20, 6)
    res = subprocess.run([sys.executable, "-m", "gaip_blender", "bake", str(first), "--out", str(tmp_path / "o.blend"),
                          "--fbx-dir", str(tmp_path / "fbx"), "--model", str(tiny_model[0])],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert (tmp_path / "fbx" / "only.fbx").stat().st_size > 1000
