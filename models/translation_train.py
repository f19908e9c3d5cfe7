"""Train the translation network (models/translation_net.py) on the corpus cache.

    python -m models.translation_train --config models/configs/translation.json [--out runs/translation]
           [--cache DIR] [--pose-model models/gaip.onnx] [--synthetic N] [--steps N] [--fresh]
           [--budget-min M] [--set section.key=value]

Inputs are the shipped pose model's joints on each clip (what the graph gets at run time), targets the
clip's ground-truth foot contacts and root velocity (mocap_data.root_truth). Loss: binary cross-entropy
of the two contacts + the root velocity error at several time scales: for n in train.scales, the mean
velocity error over consecutive n-frame chunks, squared (n = 1 is the plain velocity error; longer
chunks penalise a bias, i.e. drift). Every `short_every`-th step uses `short_window`-frame windows
(the online protocol's 26) with proportionally more of them, so the network also works on what it
gets live. Seeded and resumable like models.train (last.pt every ckpt_every steps; rerun the same
command); best.pt = lowest validation root error (the fused trajectory, mocap_data.translation_metrics).
With a wall-clock budget the cosine learning rate runs over the budget.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from gaip_mocap.gaip_blender import root_motion
from gaip_mocap.mocap_data import translation_metrics as TM

from .train import CsvLog, apply_overrides, cosine, git_commit, load_config, save_atomic
from .translation_data import Sampler, load_splits
from .translation_net import TranslationNet

TRAIN_COLS = ["step", "elapsed_s", "lr", "loss_contact", "loss_vel", "frames_per_s"]
VAL_COLS = ["step", "elapsed_s", "contact_acc", "vel_err", "root_err_cm", "drift_pct", "foot_skate_cm_s"]
TRAIN_DEFAULTS = {"lr": 2e-3, "lr_min_ratio": 0.05, "steps": 6000, "contact_weight": 1.0, "vel_weight": 1.0,
                  "scales": [1, 4, 16, 64], "grad_clip": 1.0, "log_every": 50, "val_every": 250,
                  "ckpt_every": 100}


def velocity_loss(v_pred, v_true, scales):
    total = 0.0
    for n in scales:
        t = (v_pred.shape[1] // n) * n
        if t == 0:
            continue
        d = (v_pred[:, :t] - v_true[:, :t]).reshape(v_pred.shape[0], t // n, n, 3).mean(dim=2)
        total = total + d.pow(2).sum(-1).mean()
    return total


def step_losses(net, batch, tc, noise):
    joints = batch["joints"]
    if noise:
        joints = joints + noise * torch.randn_like(joints)
    logits, v = net(batch["ori"], batch["acc"], joints)
    lc = F.binary_cross_entropy_with_logits(logits, batch["contact"])
    lv = velocity_loss(v, batch["velocity"], tc["scales"])
    return lc, lv


@torch.no_grad()
def predict(net, clip):
    """(contact (T,2), velocity (T,3)) of a whole clip (bidirectional, as the engine runs offline)."""
    net.eval()
    t = {k: torch.from_numpy(clip[k][None]) for k in ("ori", "acc", "joints")}
    logits, v = net(t["ori"], t["acc"], t["joints"])
    net.train()
    return torch.sigmoid(logits)[0].numpy(), v[0].numpy()


def validate(net, clips, fps=60.0):
    per, acc, verr = [], [], []
    for clip in clips:
        contact, v = predict(net, clip)
        acc.append(float(((contact > 0.5) == (clip["contact"] > 0.5)).mean()))
        verr.append(float(np.linalg.norm(v - clip["velocity"], axis=-1).mean()))
        trans = root_motion.take_translation(contact, v, clip["joints"], fps)
        per.append(TM.sequence_metrics(trans, clip["joints"], clip["true_joints"], fps))
    agg = TM.aggregate(per)
    out = {"contact_acc": float(np.mean(acc)), "vel_err": float(np.mean(verr))}
    out.update({k: (agg[k]["mean"] if agg[k] else float("nan")) for k in TM.KEYS})
    return out


def _args(argv):
    ap = argparse.ArgumentParser(prog="python -m models.translation_train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--out")
    ap.add_argument("--cache")
    ap.add_argument("--pose-model", help="pose model whose joints feed the network (default: config's)")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--budget-min", type=float, metavar="M")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    return ap.parse_args(argv)


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine

    args = _args(argv)
    cfg = apply_overrides(load_config(args.config), args.set)
    if args.budget_min is not None:
        cfg["train"]["budget_s"] = 60.0 * args.budget_min
    tc = {**TRAIN_DEFAULTS, **cfg["train"]}
    dc = cfg["data"]
    out = Path(args.out or Path("runs") / cfg["name"])
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.get("threads", 2)))
    torch.manual_seed(cfg["seed"])
    pose_model = args.pose_model or cfg.get("pose_model", "models/gaip.onnx")
    engine = Engine(pose_model, threads=int(cfg.get("threads", 2)), smooth=0, foot_lock=False, anchor=0)  # the graph's joints, as at run time
    t_load = time.time()
    train, val, holdout = load_splits(args.cache or dc["cache"], engine, dc.get("mirror", True),
                                      args.synthetic, cfg["seed"], dc.get("train_split", "train"))
    frames = sum(len(c["ori"]) for c in train)
    print(f"[{cfg['name']}] {len(train)} train clips ({frames / 3600:.1f} min), {len(val)} val, "
          f"{len(holdout)} held out; pose joints from {pose_model} in {time.time() - t_load:.0f} s", flush=True)
    sampler = Sampler(train, dc["window"], dc["step"], dc["batch"], cfg["seed"])
    net = TranslationNet(cfg["model"])
    opt = torch.optim.Adam(net.parameters(), lr=tc["lr"])
    budget = float(tc.get("budget_s") or 0)
    total = sys.maxsize if budget else int(tc["steps"])
    if args.steps is not None:
        total = min(total, args.steps)
    step, elapsed0, best = 0, 0.0, float("inf")
    ckpt = out / "last.pt"
    if ckpt.exists() and not args.fresh:
        st = torch.load(ckpt, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        sampler.load_state(st["sampler"])
        torch.set_rng_state(st["torch_rng"])
        step, elapsed0, best = st["step"], st["elapsed_s"], st["best"]
        print(f"[{cfg['name']}] resumed from {ckpt} at step {step}", flush=True)
    tlog = CsvLog(out / "train.csv", TRAIN_COLS, step if step else None)
    vlog = CsvLog(out / "val.csv", VAL_COLS, step if step else None)
    run = {"command": "python -m models.translation_train " + " ".join(argv if argv is not None else sys.argv[1:]),
           "config_path": str(args.config), "config": cfg, "git_commit": git_commit(), "pose_model": str(pose_model),
           "pose_model_sha256": engine.card.get("sha256"), "train_clips": len(train), "train_frames": frames,
           "val_clips": len(val), "holdout_clips": len(holdout), "torch": torch.__version__}
    (out / "run.json").write_text(json.dumps(run, indent=2))

    def checkpoint(path=ckpt):
        save_atomic({"cfg": cfg, "step": step, "model": net.state_dict(), "opt": opt.state_dict(),
                     "sampler": sampler.state(), "torch_rng": torch.get_rng_state(), "elapsed_s": elapsed,
                     "best": best}, path)

    t0, elapsed = time.time(), elapsed0
    sums, n_sum, frames_done, t_last = {}, 0, 0, time.time()
    short_every, short_w = int(dc.get("short_every", 0)), int(dc.get("short_window", 26))
    try:
        while step < total and not (budget and elapsed >= budget):
            progress = elapsed / budget if budget else step / max(int(tc["steps"]), 1)
            lr = cosine(tc["lr"], progress, tc["lr_min_ratio"])
            for g in opt.param_groups:
                g["lr"] = lr
            if short_every and step % short_every == short_every - 1:
                batch = sampler.next(dc["batch"] * max(1, dc["window"] // short_w), short_w)
            else:
                batch = sampler.next()
            lc, lv = step_losses(net, batch, tc, float(dc.get("joint_noise", 0.0)))
            loss = tc["contact_weight"] * lc + tc["vel_weight"] * lv
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), tc["grad_clip"])
            opt.step()
            step += 1
            sums["loss_contact"] = sums.get("loss_contact", 0.0) + lc.item()
            sums["loss_vel"] = sums.get("loss_vel", 0.0) + lv.item()
            n_sum += 1
            frames_done += batch["ori"].shape[0] * batch["ori"].shape[1]
            elapsed = elapsed0 + time.time() - t0
            last = step == total or bool(budget and elapsed >= budget)
            if step % tc["log_every"] == 0 or last:
                fps = frames_done / max(time.time() - t_last, 1e-9)
                tlog.write({"step": step, "elapsed_s": f"{elapsed:.1f}", "lr": f"{lr:.3g}", "frames_per_s": f"{fps:.0f}",
                            **{k: f"{v / n_sum:.5g}" for k, v in sums.items()}})
                print(f"[{cfg['name']}] step {step} contact {sums['loss_contact'] / n_sum:.4f} vel "
                      f"{sums['loss_vel'] / n_sum:.4f} lr {lr:.2g} {fps:.0f} frames/s elapsed {elapsed / 60:.1f} min",
                      flush=True)
                sums, n_sum, frames_done, t_last = {}, 0, 0, time.time()
            if step % tc["val_every"] == 0 or last:
                v = validate(net, val)
                vlog.write({"step": step, "elapsed_s": f"{elapsed:.1f}", **{k: f"{x:.5g}" for k, x in v.items()}})
                print(f"[{cfg['name']}] val step {step}: " + ", ".join(f"{k} {x:.3f}" for k, x in v.items()), flush=True)
                if v["root_err_cm"] < best:
                    best = v["root_err_cm"]
                    checkpoint(out / "best.pt")
            if step % tc["ckpt_every"] == 0 or last:
                checkpoint()
    except KeyboardInterrupt:
        checkpoint()
        print(f"[{cfg['name']}] interrupted at step {step}; rerun the same command to resume", flush=True)
        return 1
    checkpoint()
    if not (out / "best.pt").exists():
        checkpoint(out / "best.pt")
    print(f"[{cfg['name']}] done: {step} steps in {elapsed / 60:.1f} min; best val root error {best:.2f} cm", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
