"""Blender 4.2 LTS: the keyframing module, pose writing, retargeting, the mannequin and a bake run
again under bpy 4.2.x (legacy Action API: no slots), in its own venv .venv42 (`make venv42`).
Skipped when that venv is not there. Each part runs in a subprocess (one bpy per process)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PY42 = ROOT / ".venv42" / "bin" / "python"
pytestmark = [pytest.mark.blender, pytest.mark.skipif(not PY42.exists(), reason="no .venv42 (make venv42)")]
SUITES = ["tests/blender/test_keyframing.py", "tests/blender/test_armature_pose.py",
          "tests/blender/test_retarget_rig_blender.py", "tests/blender/test_mannequin_blender.py",
          "tests/blender/test_export_take.py", "tests/blender/test_take_export_operator.py",
          "tests/blender/test_smpl_body_blender.py"]


def run42(*args, timeout=600):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([str(PY42), *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)


def test_the_venv_really_has_bpy_4_2():
    res = run42("-c", "import bpy; print('VERSION', bpy.app.version[0], bpy.app.version[1])")
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("VERSION")]
    assert res.returncode == 0 and line, res.stderr[-2000:]
    assert line[0].split()[1:] == ["4", "2"]


# bpy 4.2 as a Python module segfaults at interpreter exit once the rigify add-on has been enabled
# (rigify enabled + a metarig is enough; bpy 5.0 does not), and now and then after a bake too,
# after every test has passed. The runner
# therefore leaves with os._exit(pytest's own exit code) instead of going through that teardown.
RUN_PYTEST = "import os, sys, pytest; rc = pytest.main(sys.argv[1:]); sys.stdout.flush(); os._exit(int(rc))"


def test_keyframing_pose_retarget_and_mannequin_suites_pass_under_4_2():
    res = run42("-c", RUN_PYTEST, "-q", "-p", "no:cacheprovider", *SUITES)
    tail = res.stdout[-3000:] + res.stderr[-2000:]
    assert res.returncode == 0, tail
    assert " passed" in res.stdout and "skipped" not in res.stdout.split("\n")[-2], tail


def test_a_bake_under_4_2_matches_fk(tmp_path):
    pytest.importorskip("torch")  # the tiny model is exported here, with the main venv's torch
    if run42("-c", "import onnxruntime").returncode != 0:
        pytest.skip(".venv42 has no onnxruntime (make venv42 installs it)")
    sys.path.insert(0, str(ROOT / "tests"))
    from onnx_fixture import export_tiny_model, random_take
    from gaip_blender.rotations import matrix_to_quat
    from gaip_blender.skeleton import IMU_NAMES
    from gaip_blender.takefile import TakeWriter, identity_calibration
    onnx_path, _ = export_tiny_model(tmp_path)
    ori, acc = random_take(90, seed=3)
    take = tmp_path / "walk.gtake"
    with TakeWriter(take, 60.0, IMU_NAMES, calibration=identity_calibration(6), overwrite=True) as w:
        w.append_many(np.arange(len(ori)) / 60.0, matrix_to_quat(ori), acc)
    res = run42(str(ROOT / "tests" / "blender" / "bake42_check.py"), str(onnx_path), str(take))
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("BAKE42 ")]
    assert res.returncode == 0 and line, res.stdout[-3000:] + res.stderr[-3000:]
    out = json.loads(line[-1][len("BAKE42 "):])
    assert out["bpy"].startswith("4.2") and out["frames"] == 90
    assert out["max_head_error_m"] < 1e-4, out
