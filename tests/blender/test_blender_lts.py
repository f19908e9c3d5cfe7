"""Blender LTS releases: the keyframing module, pose writing, retargeting, the mannequin and a bake run
again under bpy 4.2.x (legacy Action API: no slots) in .venv42 and bpy 4.5.x (slotted Actions
without 5.0's anim_utils helpers) in .venv45 (`make venv42 venv45`). A version whose venv is not
there is skipped. Each part runs in a subprocess (one bpy per process)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LTS = {"4.2": ROOT / ".venv42" / "bin" / "python", "4.5": ROOT / ".venv45" / "bin" / "python"}
pytestmark = pytest.mark.blender
SUITES = ["tests/blender/test_keyframing.py", "tests/blender/test_armature_pose.py",
          "tests/blender/test_retarget_rig_blender.py", "tests/blender/test_mannequin_blender.py",
          "tests/blender/test_export_take.py", "tests/blender/test_take_export_operator.py",
          "tests/blender/test_smpl_body_blender.py"]


@pytest.fixture(params=sorted(LTS))
def lts(request):
    """(version, runner): runner(*args) runs that venv's python in the repo root."""
    py = LTS[request.param]
    if not py.exists():
        pytest.skip(f"no venv for bpy {request.param} ({py.parent.parent.name}: make venv{request.param.replace('.', '')})")
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")

    def run(*args, timeout=600):
        return subprocess.run([str(py), *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)
    return request.param, run


def test_the_venv_really_has_that_bpy(lts):
    version, run = lts
    res = run("-c", "import bpy; print('VERSION', bpy.app.version[0], bpy.app.version[1])")
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("VERSION")]
    assert res.returncode == 0 and line, res.stderr[-2000:]
    assert line[0].split()[1:] == version.split(".")


# bpy 4.2 as a Python module segfaults at interpreter exit once the rigify add-on has been enabled
# (rigify enabled + a metarig is enough; bpy 5.0 does not), and now and then after a bake too,
# after every test has passed. The runner
# therefore leaves with os._exit(pytest's own exit code) instead of going through that teardown.
RUN_PYTEST = "import os, sys, pytest; rc = pytest.main(sys.argv[1:]); sys.stdout.flush(); os._exit(int(rc))"


def test_keyframing_pose_retarget_and_mannequin_suites_pass_under_lts(lts):
    _, run = lts
    res = run("-c", RUN_PYTEST, "-q", "-p", "no:cacheprovider", *SUITES)
    tail = res.stdout[-3000:] + res.stderr[-2000:]
    assert res.returncode == 0, tail
    assert " passed" in res.stdout and "skipped" not in res.stdout.split("\n")[-2], tail


def test_a_bake_under_lts_matches_fk(lts, tmp_path):
    version, run = lts
    pytest.importorskip("torch")  # the tiny model is exported here, with the main venv's torch
    if run("-c", "import onnxruntime").returncode != 0:
        pytest.skip(f"the bpy {version} venv has no onnxruntime (make installs it)")
    sys.path.insert(0, str(ROOT / "tests"))
    from onnx_fixture import export_tiny_model, write_random_take
    onnx_path, _ = export_tiny_model(tmp_path)
    take = write_random_take(tmp_path / "walk.gtake", 90, seed=3)
    res = run(str(ROOT / "tests" / "blender" / "bake_lts_check.py"), str(onnx_path), str(take))
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("BAKE_LTS ")]
    assert res.returncode == 0 and line, res.stdout[-3000:] + res.stderr[-3000:]
    out = json.loads(line[-1][len("BAKE_LTS "):])
    assert out["bpy"].startswith(version) and out["frames"] == 90
    assert out["max_head_error_m"] < 1e-4, out
