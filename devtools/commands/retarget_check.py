"""Print the retargeter's geometric figures over a mocap corpus.

Per segment (upper arm, forearm, thigh, shin, spine, neck, plus the whole trunk hips->neck for
information): median and 95th percentile of the angle between the SMPL bone (FK with neutral
offsets, after resampling to 60 fps) and the source segment; left/right swap count; twist agreement
of the forearm and lower leg about the bone axis (and how much the source twists, so agreement is
not trivially zero). Thresholds: direction median < 5 deg, p95 < 15 deg; no swaps; twist p95 < 15.
"""
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import GaipError

CHECKED = ("upper_arm", "forearm", "thigh", "shin", "spine", "neck")
TWISTS = ("forearm", "lower_leg")


def add_arguments(p):
    p.add_argument("--root", default="../shared/data/mocap", help="file or folder of mocap clips")
    p.add_argument("--limit", type=int, default=None, help="check at most N clips (spread over the corpus)")
    p.add_argument("--skeleton-map", default=None, help="skeleton map JSON for every clip (default: detect)")
    p.add_argument("--per-source", action="store_true", help="also print the figures per source folder")


def _pick(files, limit):
    if limit is None or limit >= len(files):
        return files
    sel = np.linspace(0, len(files) - 1, limit).round().astype(int)
    return [files[i] for i in sorted(set(sel))]


def _table(title, pooled, swaps, n_clips, frames, out):
    out.write(f"\n{title}: {n_clips} clips, {frames} frames compared at 60 fps\n")
    out.write(f"{'segment':<11}{'median':>9}{'p95':>9}{'max':>9}  verdict (median<5, p95<15)\n")
    ok_all = True
    for seg in CHECKED + ("trunk",):
        v = np.concatenate(pooled[f"dir_{seg}"]) if pooled[f"dir_{seg}"] else np.zeros(1)
        med, p95 = np.median(v), np.percentile(v, 95)
        ok = med < 5 and p95 < 15
        if seg in CHECKED:
            ok_all &= ok
        verdict = ("ok" if ok else "FAIL") if seg in CHECKED else "(info: hips midpoint -> neck)"
        out.write(f"{seg:<11}{med:9.2f}{p95:9.2f}{v.max():9.2f}  {verdict}\n")
    out.write(f"left/right swaps: {swaps} frames  {'ok' if swaps == 0 else 'FAIL'}\n")
    ok_all &= swaps == 0
    for t in TWISTS:
        v = np.concatenate(pooled[f"twist_{t}"]) if pooled[f"twist_{t}"] else np.zeros(1)
        r = np.concatenate(pooled[f"twist_range_{t}"]) if pooled[f"twist_range_{t}"] else np.zeros(1)
        ok = np.percentile(v, 95) < 15
        ok_all &= ok
        out.write(f"twist {t:<10} error median {np.median(v):.2f} p95 {np.percentile(v, 95):.2f} "
                  f"max {v.max():.2f} deg; source twist range p95 {np.percentile(r, 95):.1f} deg  "
                  f"{'ok' if ok else 'FAIL'}\n")
    for h, axis in (("knee", "x"), ("elbow", "y")):
        v = np.concatenate(pooled[f"hinge_{h}"]) if pooled[f"hinge_{h}"] else np.zeros(0)
        if v.size:
            out.write(f"anatomy: {h} flexion (>30 deg) about SMPL {axis}: median |cos| {np.median(v):.2f}, "
                      f"p5 {np.percentile(v, 5):.2f} (1 = pure hinge; checks absolute twist)\n")
    return ok_all


def run(args):
    from gaip_mocap.mocap_data.motion import iter_motion_files
    from gaip_mocap.mocap_data.motion.check import check_file
    root = Path(args.root)
    if not root.exists():
        print(f"error: {root} does not exist", file=sys.stderr)
        return 2
    files = _pick(list(iter_motion_files(root)), args.limit)
    pooled = defaultdict(lambda: defaultdict(list))
    swaps, clips, frames = defaultdict(int), defaultdict(int), defaultdict(int)
    refs = defaultdict(lambda: defaultdict(int))
    ref_imu = defaultdict(list)
    failed = []
    t0 = time.time()
    for i, f in enumerate(files, 1):
        try:
            r = check_file(f, args.skeleton_map)
        except GaipError as exc:
            failed.append((f, str(exc)))
            continue
        try:
            from gaip_mocap.mocap_data.motion.clipinfo import clip_info
            src = clip_info(f).source
        except Exception:
            src = "user"
        for key in (src, "ALL"):
            for k, v in r.items():
                if isinstance(v, np.ndarray):
                    pooled[key][k].append(v)
            swaps[key] += r["swaps"]
            clips[key] += 1
            frames[key] += r["frames"]
            refs[key][r["reference"].split()[0]] += 1
            if r["reference"] != "synthesized":
                ref_imu[key].append(r["ref_imu_max_deg"])
        if sys.stderr.isatty() or i % 25 == 0 or i == len(files):
            print(f"\r{i}/{len(files)} clips, {time.time() - t0:.0f} s", end="" if i < len(files) else "\n",
                  file=sys.stderr, flush=True)
    out = sys.stdout
    keys = (sorted(k for k in clips if k != "ALL") if args.per_source else []) + ["ALL"]
    ok = True
    for key in keys:
        good = _table(key, pooled[key], swaps[key], clips[key], frames[key], out)
        ref_txt = ", ".join(f"{n} {k}" for k, n in sorted(refs[key].items()))
        out.write(f"reference pose: {ref_txt}")
        if ref_imu[key]:
            out.write(f"; T-pose references map IMU joints within {max(ref_imu[key]):.1f} deg of identity")
        out.write("\n")
        if key == "ALL":
            ok = good
    for f, msg in failed:
        out.write(f"could not check: {msg}\n")
    out.write(f"{clips['ALL']} clips checked in {time.time() - t0:.1f} s; overall {'PASS' if ok and not failed else 'FAIL'}\n")
    return 0 if ok and not failed else 1
