"""Training throughput (frames/s) with and without a config's augmentation (models/augment.py).

    python -m models.augment_bench --config models/configs/cpu48p_aug.json [--cache DIR | --synthetic N]
                                   [--steps 8] [--batches 40]

The sampler alone, and whole training steps (sampler + forward/backward; same model, the two
interleaved after 3 warm-up rounds; data_share = the sampler's part of a step). Prints JSON.
"""
import argparse
import json
import os
import sys
import time

from gaip_mocap.gaip_blender.errors import InputError

from .augment import Augment


def bench(cfg, clips, steps, batches, log=print):
    """frames/s of the sampler alone and of whole training steps, without and with cfg["augment"]."""
    import torch

    from .data import WindowSampler
    from .discriminator import Discriminator
    from .regressor import build_model
    from .train import train_settings, train_step

    dc, tc = cfg["data"], train_settings(cfg)
    aug = Augment.from_config(cfg.get("augment"))
    if aug is None:
        raise InputError("the config switches no augmentation on", field="augment")
    torch.set_num_threads(int(cfg.get("threads", 2)))
    samplers = {name: WindowSampler(clips, dc["window"], dc["step"], dc["batch"], cfg["seed"], augment=a)
                for name, a in (("plain", None), ("augmented", aug))}
    frames = dc["window"] * dc["batch"]
    res = {"window": dc["window"], "batch": dc["batch"], "augment": cfg["augment"]}
    for name, s in samplers.items():          # data alone
        t = time.perf_counter()
        for _ in range(batches):
            s.next()
        res[f"sampler_{name}_frames_per_s"] = round(batches * frames / (time.perf_counter() - t))
    torch.manual_seed(cfg["seed"])
    model = build_model(cfg["model"])
    disc = Discriminator(**cfg.get("disc", {})) if tc["use_adv"] else None
    opt_g = torch.optim.Adam(model.parameters(), lr=1e-4)
    opt_d = torch.optim.Adam(disc.parameters(), lr=1e-4) if disc else None
    spent = {"plain": 0.0, "augmented": 0.0}
    data = {"plain": 0.0, "augmented": 0.0}
    warmup = 3
    for i in range(steps + warmup):           # interleaved, so load changes hit both alike
        for name, s in samplers.items():
            t0 = time.perf_counter()
            batch = s.next()
            t1 = time.perf_counter()
            train_step(model, disc, opt_g, opt_d, batch, 1, 0, tc)
            if i >= warmup:                   # torch's first steps are slow (allocation, threads)
                data[name] += t1 - t0
                spent[name] += time.perf_counter() - t0
    for name in spent:
        res[f"train_{name}_frames_per_s"] = round(steps * frames / spent[name])
        res[f"train_{name}_data_share"] = round(data[name] / spent[name], 3)
    res["train_ratio"] = round(res["train_augmented_frames_per_s"] / res["train_plain_frames_per_s"], 3)
    res["sampler_ratio"] = round(res["sampler_augmented_frames_per_s"] / res["sampler_plain_frames_per_s"], 3)
    return report(res, log)


def report(res, log=print):
    """Adds the load average (figures on a shared machine vary with it), logs res as JSON, returns it."""
    try:
        res["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    log(json.dumps(res, indent=1))
    return res


def main(argv=None):
    from .data import prepare, read_cache, synthetic_clips
    from .train import apply_overrides, load_config

    ap = argparse.ArgumentParser(prog="python -m models.augment_bench", description="augmentation throughput bench")
    ap.add_argument("--config", required=True)
    ap.add_argument("--cache", help="corpus cache (default: config data.cache)")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N", help="N synthetic clips instead")
    ap.add_argument("--steps", type=int, default=8, help="training steps timed per variant")
    ap.add_argument("--batches", type=int, default=40, help="sampler batches timed per variant")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    cfg = apply_overrides(load_config(args.config), args.set)
    if args.synthetic:
        clips = [prepare(c) for c in synthetic_clips(args.synthetic, 600, cfg["seed"])]
    else:
        clips = [prepare(c) for c in read_cache(args.cache or cfg["data"]["cache"],
                                                cfg["data"].get("train_split", "train"), mirror=False)]
    bench(cfg, clips, args.steps, args.batches)
    return 0


if __name__ == "__main__":
    sys.exit(main())
