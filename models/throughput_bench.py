"""Training throughput (frames/s) against batch size: where a CPU step's time goes.

    python -m models.throughput_bench --config models/configs/b256_control.json [--batches 32 128 256 512]
                                      [--steps 4] [--threads 1] [--synthetic 8]

One joint-phase training step (forward, backward, Adam, the discriminator every d_every steps) of the
config's model on windows of the config's length, for each batch size, interleaved round by round so
that a change of load hits every size alike, after 2 warm-up steps each. On a CPU, PyTorch runs the
GRUs of a training step as one small operation per time step and layer, so at small batches the step
is dominated by per-operation overhead, not arithmetic: frames/s grows almost linearly with the batch.
Prints JSON: frames/s per batch size and the ratio to the first size.
"""
import argparse
import sys
import time

import torch

from .augment_bench import report
from .data import WindowSampler, prepare, read_cache, synthetic_clips
from .discriminator import Discriminator
from .regressor import build_model
from .train import load_config, train_settings, train_step


def bench(cfg, clips, batches, steps, log=print):
    tc = train_settings(cfg)
    window = int(cfg["data"]["window"])
    torch.manual_seed(cfg["seed"])
    runs = {}
    for b in batches:
        model = build_model(cfg["model"])
        disc = Discriminator(**cfg.get("disc", {})) if tc["use_adv"] else None
        runs[b] = {"model": model, "disc": disc, "opt_g": torch.optim.Adam(model.parameters(), lr=1e-5),
                   "opt_d": torch.optim.Adam(disc.parameters(), lr=1e-5) if disc else None,
                   "sampler": WindowSampler(clips, window, window // 2, b, cfg["seed"]), "spent": 0.0, "i": 0}
    for rnd in range(steps + 2):
        for b, r in runs.items():
            batch = r["sampler"].next()
            t = time.perf_counter()
            train_step(r["model"], r["disc"], r["opt_g"], r["opt_d"], batch, r["i"], 0, tc)
            if rnd >= 2:
                r["spent"] += time.perf_counter() - t
            r["i"] += 1
    fps = {b: steps * b * window / r["spent"] for b, r in runs.items()}
    first = batches[0]
    res = {"window": window, "hidden": cfg["model"].get("hidden"), "threads": torch.get_num_threads(),
           "steps": steps, "frames_per_s": {str(b): round(v) for b, v in fps.items()},
           "ratio_to_batch_" + str(first): {str(b): round(v / fps[first], 2) for b, v in fps.items()}}
    return report(res, log)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.throughput_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--batches", type=int, nargs="+", default=[32, 128, 256, 512])
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--synthetic", type=int, default=0, metavar="N", help="N synthetic clips instead of the cache")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    if args.synthetic:
        clips = [prepare(c) for c in synthetic_clips(args.synthetic, 600, cfg["seed"])]
    else:
        clips = [prepare(c) for c in read_cache(cfg["data"]["cache"], cfg["data"].get("train_split", "train"),
                                                mirror=False)]
    bench(cfg, clips, args.batches, args.steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
