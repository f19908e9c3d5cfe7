"""Train GAIP (or a peer / ablation) from a config file.

    python -m models.train --config models/configs/cpu.json [--out runs/cpu] [--cache DIR]
                           [--synthetic N] [--steps N] [--fresh] [--budget-min M]
                           [--checkpoint PATH] [--resume]

Two phases (paper §4.1.3): "pretrain" trains R_l, R_a and R_p each on its own loss (L_l, L_a, L_rot)
with ground-truth inputs plus Gaussian noise (sigma noise_leaf on R_a's leaf positions, noise_pos on
R_p's positions); the three networks share no parameters and are clipped separately, so one loop
over the three is the same as three separate runs on the same batches. "joint" chains them and trains
L_l + L_a + L_rot + L_pos + adv_weight * L_adv, with D_p updated (L_D) only every d_every-th step.
Checkpoints (last.pt, best.pt by validation position error) make a killed run resume where it left
off: rerun the same command. Logs: train.csv, val.csv, run.json in the output folder.
The output folder (runs/, not in git) does not survive a fresh machine; --checkpoint PATH (or
train.checkpoint: a path, or true for models/checkpoints/<name>.pt) keeps one more copy of the
resumable state at every checkpoint, meant to be committed: last.pt's content plus the best weights
and both logs. A run resumes from whichever of last.pt and that copy is further on and rebuilds
best.pt and the logs from the copy when the output folder lacks them. --resume insists on resuming
(an error when neither exists, instead of a fresh start).
train.init_prune_from (a checkpoint of a wider GRU cascade): a fresh run starts from that model's most
used units (models/prune.py) instead of random weights; pretrain_steps 0 then fine-tunes jointly.
train.init_from (a checkpoint of the same architecture, e.g. the shipped model recovered from its .onnx by
models/recover.py): a fresh run starts from its weights (and its discriminator, if it has one);
train.warmup_steps ramps the learning rate up linearly over the first steps (Adam's first steps move
every weight by about lr, which knocks a trained model off its minimum).
train.smooth_weight (default 0) adds losses.loss_smooth, the FK joints' frame-to-frame acceleration
against the truth's (not in the paper: aimed at the jitter that sensor noise causes);
train.smooth_spare (m per frame^2, default 0: off) lowers that term where the truth itself accelerates.
train.online_smooth_weight (default 0) adds the same term on the online path's outputs (online_smoothness:
the sliding 26-frame windows of train.online_smooth_windows training windows, each one's output at the
online protocol's index); about +1/3 of a step's compute at 4 windows of 128 frames in a batch of 256.
train.ema_decay (default 0: off) keeps an exponential moving average of the weights
(models/weight_average.py); it is validated beside the raw weights (val_ema.csv), saved in every
checkpoint, and written as OUT/ema.pt, which models.export takes like best.pt.
"augment" (models/augment.py): realism, time warp and body size drawn per training window.
With a wall-clock budget (train.budget_s or --budget-min) the run stops when the budget is spent and
the schedule follows time instead of steps: pretrain gets the share pretrain_steps / (pretrain_steps +
joint_steps) of the budget, and each phase's cosine learning rate runs over its share (peer comparisons).
"""
import argparse
import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from . import losses as L
from .data import WindowSampler, prepare, read_cache, synthetic_clips, whole
from .discriminator import Discriminator
from .fk_torch import positions, sixd_to_matrix, trunk_to_full_global
from .regressor import build_model
from .weight_average import WeightAverage

TRAIN_COLS = ["step", "phase", "elapsed_s", "lr", "loss_l", "loss_a", "loss_rot", "loss_pos",
              "loss_adv", "loss_d", "frames_per_s", "loss_smooth", "loss_online_smooth"]
VAL_COLS = ["step", "phase", "elapsed_s", "val_l", "val_a", "val_rot", "val_pos", "val_ang_deg",
            "val_pos_cm"]


def load_config(path):
    with open(path) as f:
        cfg = json.load(f)
    for key in ("name", "model", "data", "train"):
        if key not in cfg:
            raise SystemExit(f"{path}: missing key {key!r}")
    return cfg


TRAIN_DEFAULTS = {"noise_leaf": 0.04, "noise_pos": 0.025, "d_every": 4, "use_adv": True,
                  "use_pos_loss": True, "adv_weight": 0.01, "grad_clip": 1.0, "lr_min_ratio": 0.05,
                  "log_every": 20, "val_every": 200, "ckpt_every": 100, "smooth_weight": 0.0, "smooth_spare": 0.0, "warmup_steps": 0,
                  "online_smooth_weight": 0.0, "online_smooth_windows": 4,
                  "ema_decay": 0.0}


def apply_overrides(cfg, items):
    """'section.key=value' pairs (value parsed as JSON, else kept as a string) -> a new config."""
    cfg = json.loads(json.dumps(cfg))
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or "." not in key:
            raise SystemExit(f"--set {item!r}: expected section.key=value")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = cfg
        *path, last = key.split(".")
        for k in path:
            node = node.setdefault(k, {})
        node[last] = value
    return cfg


def pick_device(cfg):
    """cfg["device"]: "cpu" (default), "cuda" or "auto" (cuda when available)."""
    want = cfg.get("device", "cpu")
    if want == "auto":
        want = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(want)


def to_device(batch, dev):
    return {k: v.to(dev, non_blocking=True) for k, v in batch.items()}


def train_settings(cfg):
    return {**TRAIN_DEFAULTS, **cfg["train"]}


def git_commit():
    """HEAD, with "+dirty" when models/ or gaip_blender/ differ from it."""
    try:
        head = subprocess.check_output(["git", "rev-parse", "HEAD"], text=True,
                                       stderr=subprocess.DEVNULL).strip()
        dirty = subprocess.check_output(["git", "status", "--porcelain", "--", "models", "gaip_blender"],
                                        text=True, stderr=subprocess.DEVNULL).strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def cosine(base, progress, min_ratio):
    return base * (min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0))))


def budget_schedule(elapsed, budget, pre_share):
    """(phase, progress in [0, 1]) of a wall-clock schedule: pretrain for the first pre_share of the budget."""
    switch = budget * pre_share
    if elapsed < switch:
        return "pretrain", elapsed / switch
    return "joint", (elapsed - switch) / max(budget - switch, 1e-9)


def clip_grads(model, max_norm):
    subnets = [m for m in (getattr(model, n, None) for n in ("r_l", "r_a", "r_p", "net")) if m is not None]
    for m in subnets:
        torch.nn.utils.clip_grad_norm_(m.parameters(), max_norm)


def has_cascade(model):
    return hasattr(model, "stage_l")


def pretrain_step(model, batch, tgt, tc):
    feat = model.features(batch["ori"], batch["acc"])
    out = {}
    if has_cascade(model):
        out["loss_l"] = L.loss_leaf(model.stage_l(feat), tgt)
        leaf_in = tgt["leaf"] + tc["noise_leaf"] * torch.randn_like(tgt["leaf"])
        out["loss_a"] = L.loss_pos_all(model.stage_a(feat, leaf_in), tgt)
        pos_in = tgt["pos"] + tc["noise_pos"] * torch.randn_like(tgt["pos"])
        rot6d = model.stage_p(feat, pos_in)
    else:
        rot6d = model(batch["ori"], batch["acc"])["rot6d"]
    out["loss_rot"] = L.loss_rot(rot6d, tgt)
    return out


def joint_step(model, disc, batch, tgt, tc):
    pred = model(batch["ori"], batch["acc"])
    out = {}
    if "leaf" in pred:
        out["loss_l"] = L.loss_leaf(pred["leaf"], tgt)
        out["loss_a"] = L.loss_pos_all(pred["pos"], tgt)
    out["loss_rot"] = L.loss_rot(pred["rot6d"], tgt)
    rot = sixd_to_matrix(pred["rot6d"])           # once, for L_pos, the smoothness term and D
    fk = L.fk_positions(rot) if tc["use_pos_loss"] or tc["smooth_weight"] else None
    if tc["use_pos_loss"]:
        out["loss_pos"] = L.loss_fk(pred["rot6d"], tgt, fk)
    if tc["smooth_weight"]:
        out["loss_smooth"] = L.loss_smooth(fk, tgt, tc["smooth_spare"])
    if tc["online_smooth_weight"]:
        out["loss_online_smooth"] = online_smoothness(model, batch, tgt, int(tc["online_smooth_windows"]))
    if disc is not None:
        out["loss_adv"] = L.loss_adv(disc(rot))
    return out, rot


def online_smoothness(model, batch, tgt, n_windows):
    """losses.loss_smooth on what the engine's online mode outputs: for the first n_windows training
    windows, every sliding PAST + 1 + FUTURE window's output at index PAST, in sequence (frame-to-frame
    jitter of the live path comes from consecutive windows disagreeing, which a long window never shows)."""
    from gaip_mocap.gaip_blender.online_protocol import FUTURE, PAST
    ori, acc = batch["ori"][:n_windows], batch["acc"][:n_windows]
    k, T = ori.shape[:2]
    W = PAST + 1 + FUTURE
    if T < W + 2:
        raise ValueError(f"train.online_smooth_weight needs data.window >= {W + 2} frames, got {T}")
    idx = torch.arange(T - W + 1, device=ori.device)[:, None] + torch.arange(W, device=ori.device)[None]
    n = idx.shape[0]
    o = ori[:, idx].reshape(k * n, W, *ori.shape[2:])
    a = acc[:, idx].reshape(k * n, W, *acc.shape[2:])
    rot6d = model(o, a)["rot6d"][:, PAST]                        # (k*n, ...) one frame per window
    fk = L.fk_positions(sixd_to_matrix(rot6d.reshape(k, n, *rot6d.shape[1:])))
    return L.loss_smooth(fk, {"fk": tgt["fk"][:k, PAST:PAST + n]})


def weighted_total(parts, tc):
    weights = {"loss_adv": tc["adv_weight"], "loss_smooth": tc["smooth_weight"],
               "loss_online_smooth": tc["online_smooth_weight"]}
    return sum(v * weights.get(k, 1.0) for k, v in parts.items())


def train_step(model, disc, opt_g, opt_d, batch, step, n_pre, tc):
    """One optimisation step; returns the losses (tensors) and whether D was updated."""
    tgt = L.targets(batch)
    if step < n_pre:
        parts, rot = pretrain_step(model, batch, tgt, tc), None
    else:
        if disc is not None:
            disc.requires_grad_(False)     # regressor step: D frozen (paper §3.5)
        parts, rot = joint_step(model, disc, batch, tgt, tc)
    opt_g.zero_grad(set_to_none=True)
    weighted_total(parts, tc).backward()
    clip_grads(model, tc["grad_clip"])
    opt_g.step()
    parts["d_stepped"] = False
    if step >= n_pre and disc is not None and (step - n_pre) % tc["d_every"] == 0:
        disc.requires_grad_(True)
        loss_d = L.loss_disc(disc(tgt["rot"]), disc(rot.detach()))
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()
        torch.nn.utils.clip_grad_norm_(disc.parameters(), tc["grad_clip"])
        opt_d.step()
        parts["loss_d"] = loss_d
        parts["d_stepped"] = True
    return parts


@torch.no_grad()
def validate(model, val_batches):
    model.eval()
    sums = {c: 0.0 for c in VAL_COLS[3:]}
    for batch in val_batches:
        tgt = L.targets(batch)
        pred = model(batch["ori"], batch["acc"])
        if "leaf" in pred:
            sums["val_l"] += L.loss_leaf(pred["leaf"], tgt).item()
            sums["val_a"] += L.loss_pos_all(pred["pos"], tgt).item()
        sums["val_rot"] += L.loss_rot(pred["rot6d"], tgt).item()
        sums["val_pos"] += L.loss_fk(pred["rot6d"], tgt).item()
        rot = sixd_to_matrix(pred["rot6d"])
        rel = torch.matmul(rot.transpose(-1, -2), tgt["rot"])
        cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
        sums["val_ang_deg"] += torch.rad2deg(torch.arccos(cos)).mean().item()
        fk = positions(trunk_to_full_global(rot))
        sums["val_pos_cm"] += 100 * (fk - tgt["fk"]).norm(dim=-1).mean().item()
    model.train()
    return {k: v / len(val_batches) for k, v in sums.items()}


def val_windows(clips, window, max_windows):
    """Non-overlapping windows spread evenly over the validation clips (a fixed, cheap subset)."""
    from .data import collate
    pick = [(c, s) for c, clip in enumerate(clips) for s in range(0, len(clip["ori"]) - window + 1, window)]
    if len(pick) > max_windows:
        pick = [pick[i] for i in np.linspace(0, len(pick) - 1, max_windows).round().astype(int)]
    if not pick:  # clips shorter than the window: whole clips, one at a time
        return [whole(c) for c in clips[:max_windows]]
    return [collate(clips, pick[i:i + 8], window) for i in range(0, len(pick), 8)]


class CsvLog:
    def __init__(self, path, cols, resume_step):
        self.path, self.cols = Path(path), cols
        rows = []
        if self.path.exists() and resume_step is not None:  # drop rows logged after the checkpoint
            with open(self.path) as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= resume_step]
        with open(self.path, "w", newline="") as f:
            w = csv.DictWriter(f, cols)
            w.writeheader()
            w.writerows(rows)

    def write(self, row):
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.cols).writerow({c: row.get(c, "") for c in self.cols})


def save_atomic(obj, path):
    tmp = Path(str(path) + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def repo_checkpoint_path(cfg, cli_path=None):
    """--checkpoint PATH, else train.checkpoint (a path, or true: models/checkpoints/<name>.pt), else None."""
    want = cli_path if cli_path is not None else cfg["train"].get("checkpoint")
    if want is True:
        want = Path("models") / "checkpoints" / f"{cfg['name']}.pt"
    return Path(want) if want else None


def latest_checkpoint(paths, dev):
    """(state, path) of the existing checkpoint with the most steps, or (None, None)."""
    found = []
    for p in paths:
        if p is not None and Path(p).exists():
            found.append((torch.load(p, map_location=dev, weights_only=False), Path(p)))
    if not found:
        return None, None
    return max(found, key=lambda sp: sp[0]["step"])


def restore_run_folder(st, out_dir, cfg):
    """After a resume from the repository copy on a fresh machine: best.pt and the logs it carries."""
    for name, text in (st.get("logs") or {}).items():
        if text is not None and not (out_dir / name).exists():
            (out_dir / name).write_text(text)
    if st.get("best_model") is not None and not (out_dir / "best.pt").exists():
        save_atomic({"cfg": st["cfg"], "step": st["best_step"], "model": st["best_model"], "best": st["best"],
                     "restored_from_copy": True}, out_dir / "best.pt")
    if st.get("ema_model") is not None and not (out_dir / "ema.pt").exists():
        save_atomic({**{k: v for k, v in st.items() if k != "logs"}, "model": st["ema_model"],
                     "restored_from_copy": True}, out_dir / "ema.pt")


def load_data(cfg, args):
    dc = cfg["data"]
    if args.synthetic:
        train = synthetic_clips(args.synthetic, dc.get("synthetic_frames", 600), cfg["seed"])
        val = synthetic_clips(max(1, args.synthetic // 4), dc.get("synthetic_frames", 600),
                              cfg["seed"] + 1000)
        return [prepare(c) for c in train], [prepare(c) for c in val], "synthetic"
    cache = args.cache or dc["cache"]
    train = [prepare(c) for c in read_cache(cache, dc.get("train_split", "train"),
                                            mirror=dc.get("mirror", False))]
    val = [prepare(c) for c in read_cache(cache, dc.get("val_split", "val"), mirror=False)]
    return train, val, str(cache)


def _train(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", help="output folder (default runs/<config name>)")
    ap.add_argument("--cache", help="corpus cache folder (default: config data.cache)")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N",
                    help="train on N synthetic clips instead of the corpus (smoke tests)")
    ap.add_argument("--steps", type=int, help="stop after this many steps in total (smoke tests)")
    ap.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--budget-min", type=float, metavar="M",
                    help="wall-clock training budget in minutes (sets train.budget_s; schedule by time)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config entry, e.g. model.use_sgc=false (ablations); JSON values")
    ap.add_argument("--checkpoint", metavar="PATH",
                    help="also keep the resumable state here (meant for the repository, e.g. "
                         "models/checkpoints/NAME.pt; default: train.checkpoint)")
    ap.add_argument("--resume", action="store_true",
                    help="resume from OUT/last.pt or the --checkpoint copy; fail if there is neither")
    ap.add_argument("--seed", type=int, help="override the config's seed (weights, sampler, augmentation)")
    args = ap.parse_args(argv)
    if args.resume and args.fresh:
        raise SystemExit("--resume and --fresh contradict each other")

    cfg = apply_overrides(load_config(args.config), args.set)
    if args.seed is not None:
        cfg["seed"] = int(args.seed)
    if args.budget_min is not None:
        cfg["train"]["budget_s"] = 60.0 * args.budget_min
    tc = train_settings(cfg)
    out_dir = Path(args.out or Path("runs") / cfg["name"])
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.get("threads", 2)))
    torch.manual_seed(cfg["seed"])
    np.random.seed(cfg["seed"])

    t_load = time.time()
    train_clips, val_clips, data_src = load_data(cfg, args)
    dc = cfg["data"]
    from .augment import Augment
    augment = Augment.from_config(cfg.get("augment"))
    sampler = WindowSampler(train_clips, dc["window"], dc["step"], dc["batch"], cfg["seed"], augment=augment,
                            workers=int(dc.get("workers", 0)))
    vb = val_windows(val_clips, dc.get("val_window", 256), dc.get("val_max_windows", 64))
    frames = sum(len(c["ori"]) for c in train_clips)
    print(f"[{cfg['name']}] data {data_src}: {len(train_clips)} train clips, {frames} frames "
          f"({frames / 3600:.1f} min), {len(sampler.index)} windows; {len(val_clips)} val clips; "
          f"loaded in {time.time() - t_load:.0f} s", flush=True)

    dev = pick_device(cfg)
    vb = [to_device(b, dev) for b in vb]
    model = build_model(cfg["model"]).to(dev)
    disc = Discriminator(**cfg.get("disc", {})).to(dev) if tc["use_adv"] else None
    opt_g = torch.optim.Adam(model.parameters(), lr=tc["lr"])
    opt_d = torch.optim.Adam(disc.parameters(), lr=tc.get("lr_d", tc["lr"])) if disc else None
    n_pre, n_joint = int(tc["pretrain_steps"]), int(tc["joint_steps"])
    total = n_pre + n_joint
    budget = float(tc.get("budget_s") or 0)       # 0: step schedule
    pre_share, pre_end = n_pre / max(total, 1), None   # pre_end: step where a budget run went joint
    if budget:
        total = sys.maxsize
    if args.steps is not None:
        total = min(total, args.steps)

    step, elapsed0, best = 0, 0.0, float("inf")
    ckpt = out_dir / "last.pt"
    keep = repo_checkpoint_path(cfg, args.checkpoint)
    st, st_path = (None, None) if args.fresh else latest_checkpoint([ckpt, keep], dev)
    if st is None and args.resume:
        raise SystemExit(f"--resume: no checkpoint at {ckpt}" + (f" or {keep}" if keep else ""))
    best_state, best_step = None, None
    if st is not None:
        if st_path == keep and st["cfg"].get("name") != cfg["name"]:
            raise SystemExit(f"{st_path} is a checkpoint of {st['cfg'].get('name')!r}, not {cfg['name']!r}")
        model.load_state_dict(st["model"])
        opt_g.load_state_dict(st["opt_g"])
        if disc is not None:
            disc.load_state_dict(st["disc"])
            opt_d.load_state_dict(st["opt_d"])
        sampler.load_state(st["sampler"])
        torch.set_rng_state(st["torch_rng"].cpu())
        if dev.type == "cuda" and st.get("cuda_rng") is not None:
            torch.cuda.set_rng_state_all([t.cpu() for t in st["cuda_rng"]])
        step, elapsed0, best = st["step"], st["elapsed_s"], st["best"]
        pre_end = st.get("pre_end")
        best_state, best_step = st.get("best_model"), st.get("best_step")
        restore_run_folder(st, out_dir, cfg)
        print(f"[{cfg['name']}] resumed from {st_path} at step {step}", flush=True)
    elif tc.get("init_from"):       # a fresh run that starts from a checkpoint's weights (models.recover)
        if not Path(tc["init_from"]).is_file():
            raise SystemExit(f"[{cfg['name']}] train.init_from {tc['init_from']} does not exist. A finished experiment's "
                             "state may be in git history only: `git log --oneline -- {0}` finds the commits, and "
                             "`git checkout <commit> -- {0}` restores it (models/README.md, \"Finished experiments' "
                             "states\")".format(tc["init_from"]))
        init = torch.load(tc["init_from"], map_location=dev, weights_only=False)
        model.load_state_dict(init["model"])
        if disc is not None and init.get("disc") is not None:
            disc.load_state_dict(init["disc"])
        print(f"[{cfg['name']}] starts from the weights of {tc['init_from']}"
              + ("" if disc is None or init.get("disc") is not None else " (a fresh discriminator)"), flush=True)
    elif tc.get("init_prune_from"):
        from .prune import prune_checkpoint, scoring_windows
        pruned, disc_state = prune_checkpoint(tc["init_prune_from"], cfg["model"],
                                              *scoring_windows(cfg, train_clips))
        model.load_state_dict(pruned.state_dict())
        if disc is not None and disc_state is not None:
            disc.load_state_dict(disc_state)
        print(f"[{cfg['name']}] starts from {tc['init_prune_from']} narrowed to hidden "
              f"{cfg['model']['hidden']} (models.prune)", flush=True)
    ema = None
    if float(tc["ema_decay"]) > 0:
        if st is not None and st.get("ema_model") is None:
            raise SystemExit(f"{st_path} holds no ema_model: it was written with ema_decay off")
        ema = WeightAverage(model, float(tc["ema_decay"]), st.get("ema_model") if st is not None else None)
        ema_model = build_model(cfg["model"]).to(dev)
    tlog = CsvLog(out_dir / "train.csv", TRAIN_COLS, step if step else None)
    elog = CsvLog(out_dir / "val_ema.csv", VAL_COLS, step if step else None) if ema else None
    vlog = CsvLog(out_dir / "val.csv", VAL_COLS, step if step else None)
    run_info = {"command": "python -m models.train " + " ".join(argv if argv is not None else sys.argv[1:]),
                "config_path": str(args.config), "config": cfg, "git_commit": git_commit(),
                "data": data_src, "train_clips": len(train_clips), "train_frames": frames,
                "val_clips": len(val_clips), "torch": torch.__version__, "device": str(dev)}
    (out_dir / "run.json").write_text(json.dumps(run_info, indent=2))
    if not args.synthetic and (Path(data_src) / "manifest.json").exists():   # what this run trained on
        shutil.copyfile(Path(data_src) / "manifest.json", out_dir / "manifest.json")

    stop = {"flag": False}
    def on_signal(signum, _frame):  # noqa: E306
        stop["flag"] = True
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def checkpoint(path=ckpt):
        state = {"cfg": cfg, "step": step, "model": model.state_dict(), "opt_g": opt_g.state_dict(),
                 "disc": disc.state_dict() if disc else None,
                 "opt_d": opt_d.state_dict() if opt_d else None, "sampler": sampler.state(),
                 "torch_rng": torch.get_rng_state(), "elapsed_s": elapsed,
                 "cuda_rng": torch.cuda.get_rng_state_all() if dev.type == "cuda" else None,
                 "best": best, "pre_end": pre_end, "best_model": best_state, "best_step": best_step,
                 "ema_model": ema.cpu_state() if ema else None}
        save_atomic(state, path)
        if ema is not None and path == ckpt:     # the averaged weights, in a file models.export reads
            save_atomic({**state, "model": state["ema_model"], "ema_decay": ema.decay}, out_dir / "ema.pt")
        if keep is not None and path == ckpt:    # the copy that outlives the run folder
            keep.parent.mkdir(parents=True, exist_ok=True)
            logs = {n: (out_dir / n).read_text() if (out_dir / n).exists() else None
                    for n in ("train.csv", "val.csv", "val_ema.csv")}
            save_atomic({**state, "logs": logs, "device": str(dev)}, keep)

    def validated(net, log, tag):      # validate, log the row, print it; the figures
        v = validate(net, vb)
        log.write({"step": step, "phase": phase, "elapsed_s": f"{elapsed:.1f}",
                   **{k: f"{x:.5g}" for k, x in v.items()}})
        print(f"[{cfg['name']}] val step {step}{tag}: ang {v['val_ang_deg']:.2f} deg, "
              f"pos {v['val_pos_cm']:.2f} cm, rot {v['val_rot']:.4g}", flush=True)
        return v

    model.train()
    t0, elapsed = time.time(), elapsed0
    acc_sum, acc_n, frames_done, t_last = {}, 0, 0, time.time()
    while step < total and not stop["flag"] and not (budget and elapsed >= budget):
        phase = "pretrain" if step < n_pre else "joint"
        progress = step / max(n_pre, 1) if phase == "pretrain" else (step - n_pre) / max(n_joint, 1)
        gate = n_pre                                   # train_step: pretrain while step < gate
        if budget:
            phase, progress = budget_schedule(elapsed, budget, pre_share)
            if phase == "joint" and pre_end is None:
                pre_end = step
            gate = step + 1 if pre_end is None else pre_end
        base = tc["lr"] if phase == "pretrain" else tc.get("lr_joint", tc["lr"])
        lr = cosine(base, progress, tc["lr_min_ratio"])
        if step < tc["warmup_steps"]:               # a fine-tune's fresh Adam: ramp up, don't jolt the weights
            lr *= (step + 1) / tc["warmup_steps"]
        for g in opt_g.param_groups:
            g["lr"] = lr
        batch = to_device(sampler.next(), dev)
        parts = train_step(model, disc, opt_g, opt_d, batch, step, gate, tc)
        parts.pop("d_stepped")
        if ema is not None:
            ema.update(model)
        step += 1
        for k, v in parts.items():
            acc_sum[k] = acc_sum.get(k, 0.0) + float(v.detach())
        acc_n += 1
        frames_done += batch["ori"].shape[0] * batch["ori"].shape[1]
        elapsed = elapsed0 + time.time() - t0
        last = step == total or bool(budget and elapsed >= budget)

        if step % tc["log_every"] == 0 or last:
            fps = frames_done / max(time.time() - t_last, 1e-9)
            row = {"step": step, "phase": phase, "elapsed_s": f"{elapsed:.1f}", "lr": f"{lr:.3g}",
                   "frames_per_s": f"{fps:.0f}"}
            row.update({k: f"{acc_sum[k] / acc_n:.5g}" for k in acc_sum})
            tlog.write(row)
            eta = (total - step) * elapsed / max(step, 1) / 60 if not elapsed0 else float("nan")
            eta = max(budget - elapsed, 0) / 60 if budget else eta
            shown = " ".join(f"{k[5:]}={acc_sum[k] / acc_n:.4g}" for k in acc_sum)
            of = f"{budget / 60:g} min" if budget else total
            print(f"[{cfg['name']}] step {step}/{of} {phase} {shown} lr={lr:.2g} {fps:.0f} frames/s "
                  f"elapsed {elapsed / 60:.1f} min eta {eta:.1f} min", flush=True)
            acc_sum, acc_n, frames_done, t_last = {}, 0, 0, time.time()
        if step % tc["val_every"] == 0 or last:
            v = validated(model, vlog, "")
            if phase == "joint" and v["val_pos_cm"] < best:
                best, best_step = v["val_pos_cm"], step
                best_state = {k: t.detach().cpu().clone() for k, t in model.state_dict().items()}
                checkpoint(out_dir / "best.pt")
            if ema is not None:
                ema_model.load_state_dict(ema.state)
                validated(ema_model, elog, " (ema)")
        if step % tc["ckpt_every"] == 0 or last or step == n_pre:
            checkpoint()
    checkpoint()
    if stop["flag"]:
        print(f"[{cfg['name']}] interrupted at step {step}; rerun the same command to resume", flush=True)
        return 1
    if not (out_dir / "best.pt").exists():
        checkpoint(out_dir / "best.pt")
    print(f"[{cfg['name']}] done: {step} steps in {elapsed / 60:.1f} min; best val pos {best:.2f} cm",
          flush=True)
    return 0


def main(argv=None):
    """Train; SIGINT/SIGTERM stop after the current step (checkpointed). The caller's handlers are
    restored afterwards, so an in-process run (tests) does not leave them behind."""
    previous = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _train(argv)
    finally:
        for s, handler in previous.items():
            if handler is not None:
                signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
