"""scripts/render_guide_images.py runs headless in its quick mode and writes every picture the guide
uses, each showing something (not a blank background)."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")
ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "render_guide_images.py"


def test_quick_render_writes_every_image(tmp_path):
    spec = importlib.util.spec_from_file_location("render_guide_images", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    env_out = tmp_path / "images"
    res = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--out", str(env_out)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")})
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    import matplotlib.image as mpimg
    for name in script.IMAGES:
        path = env_out / f"{name}.png"
        assert path.is_file(), f"{name}.png not written"
        px = mpimg.imread(path)
        assert px.shape[:2] == script.QUICK_SIZE[::-1]
        background = px[0, 0, :3]
        differs = np.abs(px[..., :3] - background).max(axis=-1) > 0.1
        assert differs.mean() > 0.02, f"{name}.png looks empty"
