"""How rough the offline root is, per root_sigma: the figure the translation card's fusion.root_sigma was
chosen on, beside drift, foot skating and pose jitter.

    python -m gaip_mocap.devtools.root_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--splits val,crosslab_select] [--sigmas 0,1,1.5,2,3] [--noise SPEC]

Each clip of the splits (mirrored copies left out) is solved offline with the foot lock off, its root
smoothed by each sigma (output_smoothing.smooth_along_time, float64, as gaip_blender.engine does it) and
then locked (foot_lock.lock_take), as a bake runs it. Printed per sigma: the root's acceleration RMS (its
second difference, m/s^2) beside the ground truth's, drift and foot skating
(mocap_data.translation_metrics), and the pose's jitter (mocap_data.metrics). With --noise the IMUs are
re-synthesised with that sensor realism (models.translation_eval.imu_of); the choice is made on clean
sensors only: the largest sigma whose root is still at least as rough as the true one, so the smoothing
takes out what the pose adds, not what the performer did.
"""
import argparse
import sys

import numpy as np


def root_rms(trans, fps=60.0):
    """RMS of the root's acceleration (m/s^2) by second difference; trans (T,3)."""
    trans = np.asarray(trans, np.float64)
    if len(trans) < 3:
        return float("nan")
    return float(np.sqrt((np.diff(trans, 2, axis=0) ** 2).sum(-1).mean()) * fps * fps)


def sweep(engine, clips, sigmas, realism=None):
    """{sigma: (root RMS, drift %, foot skate cm/s, pose jitter) means}, and the truth's mean root RMS."""
    from gaip_mocap.gaip_blender.fk import root_relative_joints
    from gaip_mocap.gaip_blender.foot_lock import lock_take
    from gaip_mocap.gaip_blender.output_smoothing import smooth_along_time
    from gaip_mocap.mocap_data import metrics as PM
    from gaip_mocap.mocap_data import translation_metrics as TM
    from gaip_mocap.models.translation_eval import imu_of
    rows, truth = {s: [] for s in sigmas}, []
    for clip in clips:
        ori, acc = imu_of(clip, realism)
        sol = engine.solve(ori, acc)
        true = np.asarray(clip["joints"], np.float64)
        truth.append(root_rms(true[:, 0], engine.fps))
        for s in sigmas:
            trans = smooth_along_time(sol.trans, s, np.float64) if s else sol.trans
            pose = lock_take(sol.pose, trans, sol.contact)
            m = TM.sequence_metrics(trans, root_relative_joints(pose), true, engine.fps)
            rows[s].append([root_rms(trans, engine.fps), np.nan if m["drift_pct"] is None else m["drift_pct"],
                            np.nan if m["foot_skate_cm_s"] is None else m["foot_skate_cm_s"],
                            PM.sequence_metrics(pose, clip["pose"])["jitter"]])
    return {s: tuple(np.nanmean(np.array(r, float), axis=0)) for s, r in rows.items()}, float(np.mean(truth))


def choose(results, truth_rms):
    """The largest sigma whose root RMS is at least the truth's (0 when even the first is smoother)."""
    ok = [s for s, r in results.items() if r[0] >= truth_rms]
    return max(ok) if ok else 0.0


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.output_smoothing import check_sigma
    from gaip_mocap.mocap_data.imu_realism import Realism
    from gaip_mocap.models.translation_eval import split_clips
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.root_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--splits", default="val,crosslab_select")
    ap.add_argument("--sigmas", default="0,1,1.5,2,3")
    ap.add_argument("--noise", default="acc=0.15,ori=1,bias=0.2,site=3,jitter=3,mount=3",
                    help="also scored with this sensor realism ('none' to skip); the choice uses clean sensors")
    args = ap.parse_args(argv)
    sigmas = [check_sigma(s) for s in args.sigmas.split(",")]
    engine = Engine(args.model, threads=1, foot_lock=False)
    if engine.translation is None:
        raise SystemExit(f"{args.model}: {engine.translation_note}")
    engine.translation.root_sigma = 0.0   # the sweep smooths the root itself
    clips = [c for sp in args.splits.split(",") for c in split_clips(args.cache, sp) if not c.get("mirrored")]
    print(f"{len(clips)} clips of {args.splits}")
    print("| sensors | root_sigma | root acc RMS m/s^2 (truth) | drift % | foot skate cm/s | pose jitter |")
    print("|---|---|---|---|---|---|")
    chosen = None
    for name, spec in (("clean", "none"), ("noisy", args.noise)):
        if spec == "none" and name == "noisy":
            continue
        res, truth = sweep(engine, clips, sigmas, Realism.parse(spec))
        for s, (rms, drift, skate, jitter) in res.items():
            print(f"| {name} | {s:g} | {rms:.2f} ({truth:.2f}) | {drift:.2f} | {skate:.2f} | {jitter:.2f} |", flush=True)
        if chosen is None:
            chosen = choose(res, truth)
    print(f"chosen root_sigma {chosen:g} (clean sensors: the largest whose root stays at least as rough as the truth's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
