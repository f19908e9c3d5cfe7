"""How well the shank sensors' zero-velocity update measures each gait cycle, against the take and the
ground truth: the figures gaip_blender.stride_scale's RATE_HALF and the translation card's
fusion.zupt_max_miss were chosen on.

    python -m gaip_mocap.devtools.zupt_cycles [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--splits train,val,holdout,crosslab_select,crosslab_report] [--halves 1,2,4,6]
           [--gates none,0.3,0.4,0.5,0.6] [--noise acc=0.15,ori=1,bias=0.2,site=3,jitter=3,mount=3]

Each clip (mirrored copies left out; of the training split only the walking and running clips) is solved
offline as a bake solves it but without stride scaling, once with the cache's clean IMUs and once
re-synthesised with --noise (models.translation_eval.imu_of, seeded per clip). For every cycle the scaling
would look at (stride_scale.mid_stances, _cycle_ok; the update's or the take's ankle moving at least
MIN_TRAVEL_M), three horizontal displacements of the ankle over the cycle: the update's, the take's (fused
root + pose) and the ground truth's. Printed per split, sensor kind and turn-rate half-width: the median
error of the update's and the take's displacement against the truth (m), the median true / update stride
(what a gain would have to make up), the median miss (m/s) and, per gate, the update's median error on the
cycles it keeps and how many it keeps. The report actors (crosslab_report) are printed but choose nothing.
"""
import argparse
import sys

import numpy as np


def cycle_rows(engine, clips, realism, halves):
    """[{half: (update (2,), miss (3,))}, take (2,), truth (2,)] per counting cycle of the clips."""
    from gaip_mocap.gaip_blender import stride_scale as ss
    from gaip_mocap.models.translation_eval import imu_of
    rows = []
    for clip in clips:
        ori, acc = imu_of(clip, realism)
        sol = engine.solve(ori, acc)
        acc = np.asarray(acc, np.float64)
        true = np.asarray(clip["joints"], np.float64)
        rel = sol.joints - sol.joints[:, :1]
        lev = ss.levers(np.asarray(ori)[:, ss.LEG_SENSORS])
        for f, (sensor, ankle) in enumerate(ss.LEGS):
            world = sol.trans + rel[:, ankle]
            mids = ss.mid_stances(sol.contact[:, f])
            for t0, t1 in zip(mids[:-1], mids[1:]):
                if not ss._cycle_ok(t0, t1, engine.fps):
                    continue
                by_half = {h: update_displacement(lev[t0:t1 + 1, f], np.stack(
                    [ss._rate(lev[:, f], t, engine.fps, h) for t in (t0, t1)]), acc[t0:t1 + 1, sensor], engine.fps)
                    for h in halves}
                take = (world[t1] - world[t0])[[0, 2]]
                if max(np.hypot(*take), max(np.hypot(*u) for u, _ in by_half.values())) < ss.MIN_TRAVEL_M:
                    continue
                rows.append((by_half, take, (true[t1, ankle] - true[t0, ankle])[[0, 2]]))
    return rows


def update_displacement(lever, lever_rate, acc, fps):
    """(the ankle's horizontal displacement by the update (2,), its miss (3,)): stride_scale._cycle_ratio's
    arithmetic, returned before the ratio."""
    v = np.empty_like(acc)
    v[0] = -lever_rate[0]
    v[1:] = -lever_rate[0] + np.cumsum(0.5 * (acc[1:] + acc[:-1]), axis=0) / fps
    miss = v[-1] + lever_rate[1]
    v -= miss[None] * (np.arange(len(v)) / (len(v) - 1))[:, None]
    return (np.sum(0.5 * (v[1:] + v[:-1]), axis=0) / fps + lever[-1] - lever[0])[[0, 2]], miss


def summary(rows, half, gates):
    """{"n", "update_err", "take_err", "true_over_update", "miss", "gated": {gate: (kept, update_err)}}."""
    upd = np.array([r[0][half][0] for r in rows]).reshape(-1, 2)
    miss = np.array([np.linalg.norm(r[0][half][1]) for r in rows])
    take = np.array([r[1] for r in rows]).reshape(-1, 2)
    true = np.array([r[2] for r in rows]).reshape(-1, 2)
    err = np.linalg.norm(upd - true, axis=1)
    out = {"n": len(rows), "update_err": _median(err), "take_err": _median(np.linalg.norm(take - true, axis=1)),
           "true_over_update": _median(np.linalg.norm(true, axis=1) / np.maximum(np.linalg.norm(upd, axis=1), 1e-9)),
           "miss": _median(miss), "gated": {}}
    for gate in gates:
        keep = np.ones(len(rows), bool) if gate is None else miss <= gate
        out["gated"][gate] = (int(keep.sum()), _median(err[keep]))
    return out


def _median(x):
    return float(np.median(x)) if len(x) else float("nan")


def main(argv=None):
    from gaip_mocap.gaip_blender import stride_scale as ss
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.mocap_data.activity import LOCOMOTION, activity_of
    from gaip_mocap.mocap_data.imu_realism import Realism
    from gaip_mocap.models.translation_eval import split_clips
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.zupt_cycles", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--splits", default="train,val,holdout,crosslab_select,crosslab_report")
    ap.add_argument("--halves", default="1,2,4,6", help="turn-rate half-widths (frames) to compare")
    ap.add_argument("--gates", default="none,0.3,0.4,0.5,0.6", help="max_miss gates (m/s); none: no gate")
    ap.add_argument("--noise", default="acc=0.15,ori=1,bias=0.2,site=3,jitter=3,mount=3")
    args = ap.parse_args(argv)
    halves = [int(h) for h in args.halves.split(",")]
    gates = [None if g.strip().lower() == "none" else ss.check_max_miss(g) for g in args.gates.split(",")]
    engine = Engine(args.model, threads=1)
    if engine.translation is None:
        raise SystemExit(f"{args.model}: {engine.translation_note}")
    engine.translation.zupt_strength = 0.0
    print("| split | sensors | half | cycles | update err m | take err m | true/update | miss m/s | "
          + " | ".join(f"gate {'none' if g is None else format(g, 'g')}: kept, err" for g in gates) + " |")
    print("|---" * (8 + len(gates)) + "|")
    for split in args.splits.split(","):
        clips = [c for c in split_clips(args.cache, split) if not c.get("mirrored")
                 and (split != "train" or activity_of(c.get("file", "")) in LOCOMOTION)]
        for kind, realism in (("clean", None), ("noisy", Realism.parse(args.noise))):
            rows = cycle_rows(engine, clips, realism, halves)
            for half in halves:
                s = summary(rows, half, gates)
                print(f"| {split} | {kind} | {half} | {s['n']} | {s['update_err']:.3f} | {s['take_err']:.3f} | "
                      f"{s['true_over_update']:.3f} | {s['miss']:.2f} | "
                      + " | ".join(f"{k}, {e:.3f}" for k, e in s["gated"].values()) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
