"""Sensor anchoring settings side by side: angle, position and jitter per strength and kernel, offline.

    python -m gaip_mocap.devtools.anchor_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--splits val crosslab_select] [--noise none field] [--setting 1:3 --setting 0.75:3 ...]
           [--smooth SIGMA] [--markdown]

Each clip of a split (mirrored copies left out) is solved once offline with anchoring off, then
anchored with every --setting STRENGTH:SIGMA (gaip_blender.sensor_anchor: strength 0..1, the turn's
kernel in frames, 0 unsmoothed) and smoothed as the engine hands it out (--smooth, default the engine's),
and scored with mocap_data.metrics. Noise: `none` uses the cache's IMUs; a --noise preset re-synthesises
them with that sensor realism (seeded per clip), and a calibrated preset (`field`) puts the synthesised
calibration in the loop as `evaluate --calibrate` does (mocap_data.calibration_synth). Beside each noisy
row, the jitter against the same setting's clean jitter: the issue's "jitter with noise <= 1.5x clean".
Choose settings on the selection splits only (validation and HDM05 actor bd, `crosslab_select`).
"""
import argparse
import sys
import zlib

import numpy as np

from gaip_mocap.gaip_blender import sensor_anchor as sa
from gaip_mocap.gaip_blender.output_smoothing import DEFAULT_SIGMA, smooth_take
from gaip_mocap.mocap_data import metrics as M
from gaip_mocap.mocap_data.imu_realism import Realism, wants_calibration

from .commands.smooth_option import smoothing_sigma

KEYS = ("ang_deg", "pos_cm", "jitter")


def parse_setting(text):
    """'STRENGTH:SIGMA' -> (strength, sigma)."""
    try:
        strength, sigma = (float(x) for x in text.split(":"))
        sa.check_strength(strength)
        if not sigma >= 0:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected STRENGTH:SIGMA, strength in 0..1 and sigma >= 0, got {text!r}") \
            from None
    return strength, sigma


def clip_imus(clip, noise, fps=60.0):
    """(ori, acc) of a cache clip under a --noise spec."""
    if noise == "none":
        return clip["ori"], clip["acc"]
    realism = Realism.parse(noise)
    seed = zlib.crc32(str(clip.get("id")).encode()) % 2 ** 32
    if wants_calibration(noise):
        from gaip_mocap.mocap_data.calibration_synth import calibrated_take
        ori, acc, _ = calibrated_take(clip["pose"], clip["trans"], fps, realism, seed=seed)
        return ori.astype(np.float32), acc.astype(np.float32)
    from gaip_mocap.models.translation_eval import imu_of
    return imu_of(clip, realism)


def sweep(engine, clips, noise, settings, smooth):
    """{setting or None (off): {key: mean over clips}}."""
    rows = {s: [] for s in [None] + list(settings)}
    for clip in clips:
        ori, acc = clip_imus(clip, noise, engine.fps)
        raw = engine.solve(ori, acc, mode="offline", translation=False, joints=False).pose
        for s in rows:
            pose = raw if s is None else sa.anchor(raw, np.asarray(ori, np.float32), *s)
            if smooth:
                pose = smooth_take({"pose": pose}, smooth)["pose"]
            m = M.sequence_metrics(pose, clip["pose"], fps=engine.fps)
            rows[s].append([m[k] for k in KEYS])
    return {s: dict(zip(KEYS, np.mean(v, axis=0))) for s, v in rows.items()}


def label(setting):
    return "off" if setting is None else f"strength {setting[0]:g}, kernel {setting[1]:g}"


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.models.translation_eval import split_clips

    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.anchor_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None, help="pose .onnx (default: the shipped models/gaip.onnx)")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--splits", nargs="+", default=["val", "crosslab_select"])
    ap.add_argument("--noise", nargs="+", default=["none", "field"])
    ap.add_argument("--setting", action="append", type=parse_setting, metavar="STRENGTH:SIGMA")
    ap.add_argument("--smooth", type=smoothing_sigma, default=DEFAULT_SIGMA, metavar="SIGMA")
    args = ap.parse_args(argv)
    settings = args.setting or [(sa.DEFAULT_STRENGTH, sa.CORRECTION_SIGMA)]
    engine = Engine(args.model, threads=1, translation=False, smooth=0, anchor=0, mirror=False)
    print("| split | noise | setting | angle deg | position cm | jitter | jitter / clean |")
    print("|---|---|---|---|---|---|---|")
    for split in args.splits:
        clips = [c for c in split_clips(args.cache, split) if not c.get("mirrored")]
        clean = None
        for noise in args.noise:
            res = sweep(engine, clips, noise, settings, args.smooth)
            if noise == "none":
                clean = res
            for s, m in res.items():
                ratio = f"{m['jitter'] / clean[s]['jitter']:.2f}" if clean is not None and noise != "none" else "–"
                print(f"| {split} ({len(clips)} clips) | {noise} | {label(s)} | {m['ang_deg']:.2f} | "
                      f"{m['pos_cm']:.2f} | {m['jitter']:.2f} | {ratio} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
