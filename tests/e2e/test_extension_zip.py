"""End to end: build the zip with Blender's extension tool, validate it, install it into a temporary
Blender user dir, enable it, run its operator, disable it (twice). The install runs in a
subprocess because bpy can be imported only once per process."""
import importlib.util
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")

from onnx_fixture import tiny_model  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def load_build_script():
    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "scripts" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    build = load_build_script()
    out = tmp_path_factory.mktemp("dist")
    zips = build.build(out, platforms=["linux-x64"])
    return build, zips["linux-x64"]


def test_zip_is_built_validated_and_holds_only_the_extension(linux_zip):
    build, path = linux_zip
    # build() already ran `blender_ext validate` on it; run it again here so the check is visible.
    res = subprocess.run([sys.executable, str(build.blender_ext_cli()), "validate", str(path)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    names = build.check_zip(path, "linux-x64")
    assert "blender/armature.py" in names and "gaip_blender/blender_space.py" in names
    assert not any(n.startswith(("tests/", "docs/", "scripts/")) for n in names)
    # Only what runs: every module of the runtime folders, less the developer entry point, and
    # nothing else (no devtools/, mocap_data/, examples/, dev install files).
    runtime = {f.relative_to(ROOT).as_posix() for d in ("gaip_blender", "blender", "operators", "ui")
               if (ROOT / d).is_dir() for f in (ROOT / d).rglob("*.py") if "__pycache__" not in f.parts}
    runtime -= {"gaip_blender/__main__.py"}
    assert {n for n in names if n.endswith(".py")} == runtime | {"__init__.py"}
    assert {n.split("/")[0] for n in names} <= {"__init__.py", "README.md", "blender_manifest.toml", "gaip_blender",
                                                 "blender", "operators", "ui", "models", "wheels"}, sorted(names)
    shipped_models = [n for n in names if n.startswith("models/")]
    assert "models/gaip.onnx" in shipped_models and all(n.endswith((".onnx", ".json")) and n.count("/") == 1
                                                        for n in shipped_models), shipped_models
    with zipfile.ZipFile(path) as zf:
        manifest = zf.read("blender_manifest.toml").decode()
    assert 'id = "gaip_mocap"' in manifest and 'blender_version_min = "4.2.0"' in manifest


# Runs install_check.py with `import onnxruntime` allowed only from the extension's own site-packages
# under the temporary user dir: the project venv has a stock onnxruntime of its own, which would
# otherwise be found first, and then the bake would not run on the zip's (trimmed) wheel. Prints
# where onnxruntime was imported from and what its capi/ folder held then (the wheels are removed
# again when the extension is disabled at the end).
BUNDLED_ORT_ONLY = r'''
import importlib.machinery, json, os, runpy, sys
script, user_dir = sys.argv[1], os.path.realpath(sys.argv[3])
found = {}
class BundledOnly:
    def find_spec(self, name, path=None, target=None):
        if name != "onnxruntime":
            return None
        paths = [p for p in sys.path if os.path.realpath(p).startswith(user_dir + os.sep)]
        spec = importlib.machinery.PathFinder.find_spec(name, paths)
        if spec is None:
            raise ModuleNotFoundError(f"onnxruntime is not installed under {user_dir}", name=name)
        found.update(origin=spec.origin, capi=sorted(os.listdir(os.path.join(os.path.dirname(spec.origin), "capi"))))
        return spec
sys.meta_path.insert(0, BundledOnly())
sys.argv = sys.argv[1:]
try:
    runpy.run_path(script, run_name="__main__")
finally:
    print("BUNDLED_ORT " + json.dumps(dict(found, file=getattr(sys.modules.get("onnxruntime"), "__file__", None))))
'''


def test_install_enable_use_disable_in_isolated_user_dir(linux_zip, tmp_path, tiny_model):
    _, path = linux_zip
    user_dir = tmp_path / "blender-user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_dir))
    take = ROOT / "examples" / "cmu94_indian_dance.gtake"
    res = subprocess.run([sys.executable, "-c", BUNDLED_ORT_ONLY, str(Path(__file__).with_name("install_check.py")),
                          str(path), str(user_dir), str(take), str(tiny_model[0])],
                         capture_output=True, text=True, env=env, timeout=300)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("INSTALL_CHECK ")]
    assert res.returncode == 0 and lines, res.stdout[-3000:] + res.stderr[-3000:]
    # The bake ran on the zip's onnxruntime (linux-x64: the trimmed wheel, without the C API library).
    ort = [json.loads(ln[len("BUNDLED_ORT "):]) for ln in res.stdout.splitlines() if ln.startswith("BUNDLED_ORT ")]
    assert ort and ort[-1].get("file") and ort[-1]["file"] == ort[-1]["origin"], ort
    assert Path(ort[-1]["file"]).resolve().is_relative_to(user_dir.resolve()), ort
    capi = ort[-1]["capi"]
    assert "libonnxruntime_providers_shared.so" in capi and not any(n.startswith("libonnxruntime.so") for n in capi), capi
    steps = json.loads(lines[-1][len("INSTALL_CHECK "):])["steps"]
    failed = [s for s in steps if not s["ok"]]
    assert not failed, failed
    names = [s["name"] for s in steps]
    for expected in ("install", "enabled", "wheels installed", "extension site-packages on sys.path",
                     "operator runs", "File > Import entry", "bake operator runs",
                     "menu entry gone after disable 1", "classes gone after disable 1",
                     "classes gone after disable 2", "disabled at the end"):
        assert expected in names
