"""`python -m gaip_blender bench --quick --json` runs (bpy and torch in one process) and writes the
documented keys: today's figures, positive, plus the root-translation keys (added, never renamed).
Speed itself is not asserted (shared CI machines)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy")
pytest.importorskip("torch")

from onnx_fixture import tiny_model  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[2]
KEYS = {"offline_fps", "offline_ref_fps", "online_p50_ms", "online_p99_ms", "online_ref_p99_ms",
        "keys_per_s", "keys_ref_per_s", "bake_10min_s"}
pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def test_bench_quick_writes_the_documented_json(tiny_model, tmp_path):
    out = tmp_path / "bench.json"
    res = subprocess.run([sys.executable, "-m", "gaip_blender", "bench", "--quick", "--json", str(out),
                          "--model", str(tiny_model[0])], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    figures = json.loads(out.read_text())
    # the tiny model has no translation graph: the translation flags say so and nothing else appears;
    # output smoothing and sensor anchoring are on by default, so their stream-against-stream shares are there
    smooth = {"online_smoothed_p50_ms", "online_smoothed_p99_ms", "online_unsmoothed_p50_ms",
              "online_unsmoothed_p99_ms"}
    anchored = {"online_anchored_p50_ms", "online_anchored_p99_ms", "online_unanchored_p50_ms",
                "online_unanchored_p99_ms"}
    # the mirror mean is on by default: the one-pass offline figure is there too
    assert set(figures) == KEYS | {"translation", "bake_10min_translation", "offline_single_pass_fps"} | smooth | anchored
    assert all(figures[k] > 0 for k in KEYS | smooth | anchored | {"offline_single_pass_fps"})
    assert "one pass (mirror mean off)" in res.stdout
    assert "output smoothing, pushed in turn" in res.stdout and "sensor anchoring, pushed in turn" in res.stdout
    assert figures["translation"] == 0.0 and figures["bake_10min_translation"] == 0.0
    for label in ("1. offline", "2. online p50", "online p99", "3. keys/s", "4. 10-minute take"):
        assert label in res.stdout
