"""devtools.level_sweep: its figures on a tiny pair, and a setting over the angle-cost bound is not chosen."""
import numpy as np
import pytest

pytest.importorskip("torch")

from gaip_mocap.devtools import level_sweep as LS  # noqa: E402
from gaip_mocap.devtools.stride_online_sweep import choose  # noqa: E402

from onnx_fixture import tiny_model, tiny_pair  # noqa: E402,F401


def test_figures_score_drift_skate_height_and_the_lock_cost(tiny_pair):  # noqa: F811
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.models.data import synthetic_clips
    engine = Engine(*tiny_pair[:2])
    clips = synthetic_clips(2, 150, 3)
    for c in clips:
        c["_unlocked"] = 0.0
    drift, skate, height, cost = LS.figures(engine, clips, "offline", locked_cost=True)
    assert all(np.isfinite(v) for v in (skate, height, cost)) and cost >= 0.0
    assert np.isnan(LS.figures(engine, clips, "online")[3])


def test_an_unbounded_setting_is_kept_out_by_its_guards():
    off = (None, {"train": 8.0}, {"val": (15.0, -0.5)})
    cheap = ((0.5, 0.1), {"train": 7.5}, {"val": (15.1, -0.3)})
    costly = ((1.0, 0.1), {"train": 7.0}, {"val": (np.inf, np.inf)})   # what the sweep passes over the angle bound
    assert choose([off, cheap, costly], 0.5) == (0.5, 0.1)
