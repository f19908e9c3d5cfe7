"""The measurement tools of models/: the adversary's gradient share and throughput by batch size."""
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.models import adv_probe, throughput_bench  # noqa: E402
from gaip_mocap.models.data import prepare, synthetic_clips  # noqa: E402
from gaip_mocap.models.train import load_config, main  # noqa: E402

TINY = "models/configs/tiny.json"


def test_adv_probe_measures_a_share_that_grows_with_the_weight(tmp_path):
    out = tmp_path / "run"
    assert main(["--config", TINY, "--synthetic", "2", "--out", str(out)]) == 0
    st = torch.load(out / "last.pt", map_location="cpu", weights_only=False)
    clips = [prepare(c) for c in synthetic_clips(2, 120, 0)]
    low = adv_probe.probe(st, clips, batches=1)
    st["cfg"]["train"]["adv_weight"] = 1.0
    high = adv_probe.probe(st, clips, batches=1)
    assert 0.0 < low["adv_share_of_gradient"] < high["adv_share_of_gradient"] <= 1.0
    assert 0.0 <= low["score_fake_mean"] <= 1.0 and 0.0 <= low["saturated_share"] <= 1.0
    # through the sigmoid, |d(s - 1)^2 / dz| = 2 (1 - s)^2 s is at most 8/27 whatever D says
    assert 0.0 < low["dadv_dz_sigmoid"] <= 8 / 27 + 1e-6 and low["dadv_dz_raw"] > 0.0


def test_throughput_bench_reports_every_batch_size():
    torch.set_num_threads(1)
    cfg = load_config(TINY)
    clips = [prepare(c) for c in synthetic_clips(2, 120, 0)]
    res = throughput_bench.bench(cfg, clips, [2, 4], steps=1, log=lambda *_: None)
    assert set(res["frames_per_s"]) == {"2", "4"} and all(v > 0 for v in res["frames_per_s"].values())
    assert res["ratio_to_batch_2"]["2"] == 1.0
