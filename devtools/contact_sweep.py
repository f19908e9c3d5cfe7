"""How well the translation graph's contact head finds the ground, per joints_sigma, with clean and with
noisy sensors: the figure the translation card's fusion.joints_sigma was chosen on.

    python -m gaip_mocap.devtools.contact_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--splits val,crosslab_select] [--sigmas 0,1,1.5,2,3]
           [--noise acc=0.15,ori=1,bias=0.2,site=3,jitter=3,mount=3]

Each clip of the splits (mirrored copies left out) is solved offline as a bake solves it, once with the
cache's clean IMUs and once re-synthesised with --noise (models.translation_eval.imu_of, seeded per clip),
for every sigma (gaip_blender.translation smooths the pose graph's joints by it before the graph reads
them). Printed per sigma and sensor kind: on the frames where the ground truth has a foot on the ground
(mocap_data.translation_metrics.foot_contacts), the mean contact probability and the share at or above
the foot lock's threshold (foot_lock.DEFAULT_ON). The choice: the smallest sigma whose noisy figures are
both at least the clean ones without smoothing (the first sigma, 0), i.e. that gives the contact head back
what the noise took. None qualifying: the largest sigma, said so.
"""
import argparse
import sys

import numpy as np


def contact_scores(engine, clips, realism):
    """(mean contact probability, share >= the lock's threshold) over the true contact foot-frames."""
    from gaip_mocap.gaip_blender.foot_lock import DEFAULT_ON
    from gaip_mocap.mocap_data.translation_metrics import foot_contacts
    from gaip_mocap.models.translation_eval import imu_of
    total = held = count = 0.0
    for clip in clips:
        ori, acc = imu_of(clip, realism)
        contact = engine.solve(ori, acc).contact
        truth = foot_contacts(np.asarray(clip["joints"], np.float64), engine.fps)
        total += float(contact[truth].sum())
        held += float((contact[truth] >= DEFAULT_ON).sum())
        count += float(truth.sum())
    return (total / count, held / count) if count else (float("nan"), float("nan"))


def choose(rows):
    """rows: [(sigma, clean scores, noisy scores)] with the unsmoothed sigma first -> (sigma, met)."""
    reference = rows[0][1]
    for sigma, _, noisy in rows:
        if noisy[0] >= reference[0] and noisy[1] >= reference[1]:
            return sigma, True
    return rows[-1][0], False


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.output_smoothing import check_sigma
    from gaip_mocap.mocap_data.imu_realism import Realism
    from gaip_mocap.models.translation_eval import split_clips
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.contact_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--splits", default="val,crosslab_select")
    ap.add_argument("--sigmas", default="0,1,1.5,2,3")
    ap.add_argument("--noise", default="acc=0.15,ori=1,bias=0.2,site=3,jitter=3,mount=3")
    args = ap.parse_args(argv)
    sigmas = [check_sigma(s) for s in args.sigmas.split(",")]
    realism = Realism.parse(args.noise)
    engine = Engine(args.model, threads=1)
    if engine.translation is None:
        raise SystemExit(f"{args.model}: {engine.translation_note}")
    clips = [c for sp in args.splits.split(",") for c in split_clips(args.cache, sp) if not c.get("mirrored")]
    print(f"{len(clips)} clips of {args.splits}; noisy = {args.noise}")
    print("| joints_sigma | clean: contact on the ground / share held | noisy: contact / share held |")
    print("|---|---|---|")
    rows = []
    for sigma in sigmas:
        engine.translation.joints_sigma = sigma
        clean, noisy = contact_scores(engine, clips, None), contact_scores(engine, clips, realism)
        rows.append((sigma, clean, noisy))
        print(f"| {sigma:g} | {clean[0]:.3f} / {clean[1]:.3f} | {noisy[0]:.3f} / {noisy[1]:.3f} |", flush=True)
    sigma, met = choose(rows)
    print(f"chosen joints_sigma {sigma:g}" + ("" if met else " (none restores the clean figures: the largest tried)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
