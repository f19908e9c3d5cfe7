"""Training of the GAIP model on synthetic motion: overfitting, the adversarial schedule, resuming."""
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.models import losses as L  # noqa: E402
from gaip_mocap.models.data import WindowSampler, prepare, synthetic_clips  # noqa: E402
from gaip_mocap.models.discriminator import Discriminator  # noqa: E402
from gaip_mocap.models.regressor import build_model  # noqa: E402
from gaip_mocap.models.train import load_config, main, train_settings, train_step  # noqa: E402

TINY = "models/configs/tiny.json"


def _setup(seed=0, batch=2, window=32):
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    cfg = load_config(TINY)
    clips = [prepare(c) for c in synthetic_clips(2, 64, seed)]
    sampler = WindowSampler(clips, window, window, batch, seed)
    model = build_model(cfg["model"])
    disc = Discriminator(**cfg["disc"])
    opt_g = torch.optim.Adam(model.parameters(), lr=3e-3)
    opt_d = torch.optim.Adam(disc.parameters(), lr=1e-3)
    return cfg, train_settings(cfg), sampler, model, disc, opt_g, opt_d


def test_tiny_config_overfits_one_batch():
    cfg, tc, sampler, model, disc, opt_g, opt_d = _setup()
    batch = sampler.next()
    tc = {**tc, "use_adv": False, "grad_clip": 10.0}

    def total():
        with torch.no_grad():
            model.eval()
            tgt = L.targets(batch)
            out = model(batch["ori"], batch["acc"])
            model.train()
            return float(L.loss_leaf(out["leaf"], tgt) + L.loss_pos_all(out["pos"], tgt)
                         + L.loss_rot(out["rot6d"], tgt) + L.loss_fk(out["rot6d"], tgt))

    start = total()
    for step in range(60):    # joint phase from the first step (n_pre = 0), no adversary
        train_step(model, None, opt_g, None, batch, step, 0, tc)
    end = total()
    assert np.isfinite(end) and end < start / 5, (start, end)


def test_discriminator_steps_only_every_kth_iteration():
    cfg, tc, sampler, model, disc, opt_g, opt_d = _setup()
    assert tc["d_every"] == 4
    n_pre = 2
    stepped = []
    for step in range(n_pre + 9):
        before = [p.detach().clone() for p in disc.parameters()]
        parts = train_step(model, disc, opt_g, opt_d, sampler.next(), step, n_pre, tc)
        changed = any(not torch.equal(b, p) for b, p in zip(before, disc.parameters()))
        assert changed == parts["d_stepped"]
        stepped.append(parts["d_stepped"])
        for k, v in parts.items():
            if k != "d_stepped":
                assert torch.isfinite(v), (step, k)
        if step >= n_pre:
            assert "loss_adv" in parts and 0.0 <= float(parts["loss_adv"]) <= 1.0
        else:
            assert "loss_adv" not in parts     # pretraining has no adversary
    assert stepped == [False, False] + [(s % 4) == 0 for s in range(9)]
    assert all(p.grad is None or torch.isfinite(p.grad).all() for p in disc.parameters())


def _final_weights(out):
    st = torch.load(out / "last.pt", weights_only=False)
    return st["step"], st["model"]


def test_killed_run_resumes_to_the_same_weights(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(a)]) == 0
    # the same run "killed" after 5 steps, then restarted with the same command
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(b), "--steps", "9"]) == 0
    assert _final_weights(b)[0] == 9
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(b)]) == 0
    (sa, wa), (sb, wb) = _final_weights(a), _final_weights(b)
    assert sa == sb == 14
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    rows = (b / "train.csv").read_text().splitlines()
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps == sorted(set(steps))                 # no rows duplicated by the restart
    run = json.loads((b / "run.json").read_text())
    assert run["config"]["name"] == "tiny"


@pytest.mark.parametrize("config", ["cpu", "paper", "tiny", "transpose", "dip"])
def test_every_config_builds_a_model_that_trains(config):
    torch.set_num_threads(1)
    cfg = load_config(f"models/configs/{config}.json")
    tc = train_settings(cfg)
    model = build_model(cfg["model"])
    disc = Discriminator(**cfg.get("disc", {})) if tc["use_adv"] else None
    opt_g = torch.optim.Adam(model.parameters(), lr=1e-3)
    opt_d = torch.optim.Adam(disc.parameters(), lr=1e-3) if disc else None
    clips = [prepare(c) for c in synthetic_clips(1, 20, 0)]
    batch = WindowSampler(clips, 16, 16, 1, 0).next()
    n_pre = int(tc["pretrain_steps"] > 0)
    for step in range(n_pre + 1):     # one pretraining step (if the config has that phase), one joint
        parts = train_step(model, disc, opt_g, opt_d, batch, step, n_pre, tc)
        assert all(torch.isfinite(v) for k, v in parts.items() if k != "d_stepped")
    assert ("loss_adv" in parts) == tc["use_adv"] and ("loss_pos" in parts) == tc["use_pos_loss"]


def test_ablation_switches_change_the_network():
    from gaip_mocap.models.train import apply_overrides
    cfg = load_config(TINY)
    n = lambda c: sum(p.numel() for p in build_model(c["model"]).parameters())  # noqa: E731
    full = n(cfg)
    assert n(apply_overrides(cfg, ["model.use_sgc=false"])) < full            # V1: no s-GC layers
    uni = build_model(apply_overrides(cfg, ["model.uni_adjacency=true"])["model"])
    assert uni.r_p.sgc[0].num_kernels == 1 and build_model(cfg["model"]).r_p.sgc[0].num_kernels == 3
    assert apply_overrides(cfg, ["train.use_adv=false"])["train"]["use_adv"] is False


def test_smoothness_loss_scores_shake_not_offsets():
    """loss_smooth is zero for the truth, for the truth shifted by a constant, and grows with shake."""
    torch.manual_seed(0)
    truth = torch.cumsum(0.01 * torch.randn(2, 40, 24, 3), dim=1)      # smooth-ish joint paths
    tgt = {"fk": truth}
    assert float(L.loss_smooth(truth, tgt)) == 0.0
    assert float(L.loss_smooth(truth + 0.05, tgt)) < 1e-12            # an offset has no acceleration
    small = float(L.loss_smooth(truth + 0.002 * torch.randn_like(truth), tgt))
    large = float(L.loss_smooth(truth + 0.01 * torch.randn_like(truth), tgt))
    assert 0.0 < small < large


def test_smooth_spare_lowers_the_term_only_where_the_truth_accelerates():
    """The same shake costs less on a frame where the truth has an impulse (a landing) than on a calm
    one; with spare 0 the two cost the same, and a large spare gives back the plain term."""
    truth = torch.zeros(1, 30, 24, 3)
    truth[:, 15:, 4, 1] = 0.02 * torch.arange(15.0)                  # knee starts moving at frame 15: an impulse
    tgt = {"fk": truth}

    def shaken(frame):
        x = truth.clone()
        x[:, frame, 4, 0] += 0.003
        return x
    calm, impulse = shaken(6), shaken(15)
    assert abs(float(L.loss_smooth(calm, tgt)) - float(L.loss_smooth(impulse, tgt))) < 1e-12
    assert float(L.loss_smooth(impulse, tgt, 0.005)) < 0.5 * float(L.loss_smooth(calm, tgt, 0.005))
    assert abs(float(L.loss_smooth(calm, tgt, 0.005)) - float(L.loss_smooth(calm, tgt))) < 1e-12
    assert abs(float(L.loss_smooth(impulse, tgt, 1e3)) / float(L.loss_smooth(impulse, tgt)) - 1) < 1e-6


def test_online_smoothness_scores_the_online_protocols_frame_sequence():
    """online_smoothness equals loss_smooth over the frames the live path would output: one window of
    PAST + 1 + FUTURE frames per output frame, its output at index PAST."""
    from gaip_mocap.gaip_blender.online_protocol import FUTURE, PAST
    from gaip_mocap.models.fk_torch import sixd_to_matrix
    from gaip_mocap.models.train import online_smoothness
    cfg, tc, sampler, model, *_ = _setup(window=40, batch=3)
    model.eval()
    batch = sampler.next()
    tgt = L.targets(batch)
    with torch.no_grad():
        got = online_smoothness(model, batch, tgt, 2)
        frames = range(PAST, 40 - FUTURE)
        out = torch.stack([model(batch["ori"][:2, t - PAST:t + FUTURE + 1],
                                 batch["acc"][:2, t - PAST:t + FUTURE + 1])["rot6d"][:, PAST] for t in frames], 1)
        want = L.loss_smooth(L.fk_positions(sixd_to_matrix(out)), {"fk": tgt["fk"][:2, PAST:40 - FUTURE]})
    assert float(got) > 0 and abs(float(got) - float(want)) < 1e-6 * max(1.0, float(want))


def test_online_smooth_weight_logs_the_term(tmp_path):
    out = tmp_path / "on"
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(out), "--steps", "3",
                 "--set", "train.online_smooth_weight=5", "--set", "train.online_smooth_windows=1",
                 "--set", "train.log_every=1", "--set", "train.pretrain_steps=0"]) == 0
    rows = (out / "train.csv").read_text().splitlines()
    col = rows[0].split(",").index("loss_online_smooth")
    assert all(float(r.split(",")[col]) > 0 for r in rows[1:])


def test_smooth_weight_adds_the_term_and_changes_the_step():
    cfg, tc, sampler, model, disc, opt_g, opt_d = _setup()
    batch = sampler.next()
    state = {k: v.clone() for k, v in model.state_dict().items()}
    plain = train_step(model, None, opt_g, None, batch, 0, 0, {**tc, "use_adv": False})
    after_plain = {k: v.clone() for k, v in model.state_dict().items()}
    assert "loss_smooth" not in plain
    model.load_state_dict(state)
    opt_g = torch.optim.Adam(model.parameters(), lr=3e-3)
    smooth = train_step(model, None, opt_g, None, batch, 0, 0, {**tc, "use_adv": False, "smooth_weight": 50.0})
    assert float(smooth["loss_smooth"]) > 0.0
    assert torch.allclose(smooth["loss_pos"], plain["loss_pos"])       # same forward pass, one more term
    assert any(not torch.equal(after_plain[k], v) for k, v in model.state_dict().items())


def test_warmup_ramps_the_learning_rate_from_the_first_step(tmp_path):
    out = tmp_path / "warm"
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(out), "--steps", "4",
                 "--set", "train.warmup_steps=4", "--set", "train.log_every=1"]) == 0
    rows = (out / "train.csv").read_text().splitlines()[1:]
    lrs = [float(r.split(",")[3]) for r in rows]
    base = load_config(TINY)["train"]["lr"]
    assert len(lrs) == 4 and lrs[0] < lrs[1] < lrs[2] <= base * 1.0001
    assert abs(lrs[0] - base / 4) / lrs[0] < 0.01       # step 1 of 4: a quarter of the (not yet decayed) rate


def test_weight_average_follows_the_exponential_recursion():
    from gaip_mocap.models.weight_average import WeightAverage
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    w0 = model.weight.detach().clone()
    avg = WeightAverage(model, 0.9)
    expected = w0.clone()
    for _ in range(3):
        with torch.no_grad():
            model.weight.add_(torch.randn_like(model.weight))
        avg.update(model)
        expected = 0.9 * expected + 0.1 * model.weight.detach()
    assert torch.allclose(avg.state["weight"], expected, atol=1e-6)
    assert not torch.allclose(avg.state["weight"], model.weight.detach())
    with pytest.raises(ValueError, match="ema_decay"):
        WeightAverage(model, 1.0)


def test_ema_run_writes_averaged_weights_that_resume_exactly(tmp_path):
    ema = ["--set", "train.ema_decay=0.8"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(a), *ema]) == 0
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(b), "--steps", "9", *ema]) == 0
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(b), *ema]) == 0
    ea = torch.load(a / "ema.pt", weights_only=False)
    eb = torch.load(b / "ema.pt", weights_only=False)
    last = torch.load(a / "last.pt", weights_only=False)
    assert ea["step"] == eb["step"] == 14 and ea["ema_decay"] == 0.8
    for k in ea["model"]:
        assert torch.equal(ea["model"][k], eb["model"][k]), k
    assert any(not torch.equal(ea["model"][k], last["model"][k]) for k in last["model"])
    model = build_model(ea["cfg"]["model"])
    model.load_state_dict(ea["model"])                 # what models.export loads
    assert (a / "val_ema.csv").read_text().splitlines()[0].startswith("step,")
    # a run resumed with the average switched on but saved without it says so
    c = tmp_path / "c"
    assert main(["--config", TINY, "--synthetic", "3", "--out", str(c), "--steps", "5"]) == 0
    with pytest.raises(SystemExit, match="ema_model"):
        main(["--config", TINY, "--synthetic", "3", "--out", str(c), *ema])


def test_seed_flag_overrides_the_config_seed_and_changes_the_weights(tmp_path):
    import torch
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for out, extra in ((a, []), (b, ["--seed", "7"]), (c, ["--seed", "7"])):
        assert main(["--config", TINY, "--synthetic", "3", "--out", str(out), "--steps", "2", *extra]) == 0
    assert json.loads((b / "run.json").read_text())["config"]["seed"] == 7
    wa, wb, wc = (torch.load(p / "last.pt", weights_only=False)["model"] for p in (a, b, c))
    assert any(not torch.equal(wa[k], wb[k]) for k in wa)      # another seed, other weights
    assert all(torch.equal(wb[k], wc[k]) for k in wb)          # the same seed, the same run
