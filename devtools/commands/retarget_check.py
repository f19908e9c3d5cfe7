"""Print the retargeter's geometric figures over a mocap corpus, with a verdict.

Per segment (upper arm, forearm, thigh, shin, spine, neck, plus the whole trunk hips->neck for
information): median and 95th percentile of the angle between the SMPL bone (FK with neutral
offsets, after resampling to 60 fps) and the source segment; left/right swap count; twist agreement
of the forearm and lower leg about the bone axis (and how much the source twists, so agreement is
not trivially zero); anatomy: knees must flex about SMPL x and elbows about SMPL y (median |cos|
>= 0.8 over frames flexing > 30 deg, per clip and pooled), which catches a wrong absolute twist.
Thresholds: direction median < 5 deg, p95 < 15 deg; no swaps; twist p95 < 15.

A figure with nothing behind it (no frame compared, a source that never twists) is printed as
"not measured" and fails the run; a hinge with no frame flexing > 30 deg is "no frames to judge" and
does not. `overall FAIL` exits with status 1. --json writes the same figures.
"""
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import GaipError

CHECKED = ("upper_arm", "forearm", "thigh", "shin", "spine", "neck")
TWISTS = ("forearm", "lower_leg")
MIN_TWIST_RANGE_DEG = 1.0   # a source twisting less than this gives a twist agreement of nothing


def add_arguments(p):
    p.add_argument("--root", default="../shared/data/mocap", help="file or folder of mocap clips")
    p.add_argument("--limit", type=int, default=None, help="check at most N clips (spread over the corpus)")
    p.add_argument("--skeleton-map", default=None, help="skeleton map JSON for every clip (default: detect)")
    p.add_argument("--per-source", action="store_true", help="also print the figures per source folder")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the figures as JSON")


def _pick(files, limit):
    if limit is None or limit >= len(files):
        return files
    sel = np.linspace(0, len(files) - 1, limit).round().astype(int)
    return [files[i] for i in sorted(set(sel))]


def _pool(pooled, key):
    return np.concatenate(pooled[key]) if pooled[key] else np.zeros(0)


def _table(title, pooled, swaps, n_clips, frames, out):
    """Print one table; returns (figures dict, reasons the table does not pass)."""
    from gaip_mocap.mocap_data.motion.anatomy import HINGES, MIN_COS, MIN_FLEX_DEG, judge_values
    out.write(f"\n{title}: {n_clips} clips, {frames} frames compared at 60 fps\n")
    out.write(f"{'segment':<11}{'median':>9}{'p95':>9}{'max':>9}  verdict (median<5, p95<15)\n")
    figs, bad = {"clips": n_clips, "frames": frames, "segments": {}, "twist": {}, "anatomy": {}}, []
    for seg in CHECKED + ("trunk",):
        v = _pool(pooled, f"dir_{seg}")
        if not v.size:
            out.write(f"{seg:<11}  not measured (no frames compared)\n")
            figs["segments"][seg] = {"verdict": "not measured"}
            if seg in CHECKED:
                bad.append(f"{seg} direction not measured")
            continue
        med, p95 = float(np.median(v)), float(np.percentile(v, 95))
        ok = med < 5 and p95 < 15
        verdict = ("ok" if ok else "FAIL") if seg in CHECKED else "(info: hips midpoint -> neck)"
        if seg in CHECKED and not ok:
            bad.append(f"{seg} direction median {med:.2f} p95 {p95:.2f}")
        out.write(f"{seg:<11}{med:9.2f}{p95:9.2f}{v.max():9.2f}  {verdict}\n")
        figs["segments"][seg] = {"median": round(med, 3), "p95": round(p95, 3), "max": round(float(v.max()), 3),
                                 "verdict": verdict if seg in CHECKED else "info"}
    out.write(f"left/right swaps: {swaps} frames  {'ok' if swaps == 0 else 'FAIL'}\n")
    figs["swaps"] = swaps
    if swaps:
        bad.append(f"{swaps} left/right swaps")
    for t in TWISTS:
        v, r = _pool(pooled, f"twist_{t}"), _pool(pooled, f"twist_range_{t}")
        if not v.size:
            out.write(f"twist {t:<10} not measured (no source frame to compare)\n")
            figs["twist"][t] = {"verdict": "not measured"}
            bad.append(f"twist {t} not measured")
            continue
        p95, rng = float(np.percentile(v, 95)), float(np.percentile(r, 95))
        if rng < MIN_TWIST_RANGE_DEG:
            verdict = f"not measured (the source twists {rng:.1f} deg: nothing to agree with)"
            bad.append(f"twist {t} not measured")
        else:
            verdict = "ok" if p95 < 15 else "FAIL"
            if p95 >= 15:
                bad.append(f"twist {t} p95 {p95:.2f}")
        out.write(f"twist {t:<10} error median {np.median(v):.2f} p95 {p95:.2f} "
                  f"max {v.max():.2f} deg; source twist range p95 {rng:.1f} deg  {verdict}\n")
        figs["twist"][t] = {"median": round(float(np.median(v)), 3), "p95": round(p95, 3),
                            "source_range_p95": round(rng, 2), "verdict": verdict.split(" (")[0]}
    for h in HINGES:
        hv = judge_values(h, _pool(pooled, f"hinge_{h}"))
        head = f"anatomy: {h} flexion (>{MIN_FLEX_DEG:.0f} deg) about SMPL {hv.axis}: "
        if not hv.judged:
            out.write(head + f"no frames to judge (none flex more than {MIN_FLEX_DEG:.0f} deg)\n")
        else:
            verdict = "ok" if hv.ok else f"FAIL (needs median >= {MIN_COS})"
            out.write(head + f"median |cos| {hv.median:.2f}, p5 {hv.p5:.2f} (1 = pure hinge; checks absolute "
                      f"twist)  {verdict}\n")
            if not hv.ok:
                bad.append(f"{h} anatomy median |cos| {hv.median:.2f}")
        figs["anatomy"][h] = hv.as_dict()
    return figs, bad


def run(args):
    from gaip_mocap.mocap_data.motion import iter_motion_files
    from gaip_mocap.mocap_data.motion.anatomy import REST_HINT
    from gaip_mocap.mocap_data.motion.check import check_file
    from gaip_mocap.mocap_data.motion.clipinfo import clip_info
    root = Path(args.root)
    if not root.exists():
        print(f"error: {root} does not exist", file=sys.stderr)
        return 2
    files = _pick(list(iter_motion_files(root)), args.limit)
    pooled = defaultdict(lambda: defaultdict(list))
    swaps, clips, frames = defaultdict(int), defaultdict(int), defaultdict(int)
    refs = defaultdict(lambda: defaultdict(int))
    ref_imu = defaultdict(list)
    failed, per_clip = [], []
    t0 = time.time()
    for i, f in enumerate(files, 1):
        try:
            r = check_file(f, args.skeleton_map)
        except GaipError as exc:
            failed.append((f, str(exc)))
            continue
        src = clip_info(f).source
        per_clip.append({"file": str(f), "source": src, "reference": r["reference"], "frames": r["frames"],
                         "anatomy": r["anatomy"]})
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
    keys = ((sorted(k for k in clips if k != "ALL") if args.per_source else []) + ["ALL"]) if clips["ALL"] else []
    reasons, tables = [], {}
    for key in keys:
        figs, bad = _table(key, pooled[key], swaps[key], clips[key], frames[key], out)
        ref_txt = ", ".join(f"{n} {k}" for k, n in sorted(refs[key].items()))
        out.write(f"reference pose: {ref_txt}")
        if ref_imu[key]:
            out.write(f"; T-pose references map IMU joints within {max(ref_imu[key]):.1f} deg of identity")
        out.write("\n")
        figs["reference"] = dict(refs[key])
        tables[key] = figs
        if key == "ALL":
            reasons += bad
    bad_clips = [c for c in per_clip if not c["anatomy"].ok]
    for c in bad_clips:
        out.write(f"anatomy FAIL {c['file']}: {c['anatomy'].reason()} (rest pose: {c['reference']})\n")
    if bad_clips:
        out.write(f"  to fix: {REST_HINT}\n")
        reasons.append(f"{len(bad_clips)} clip(s) fail anatomy")
    if not clips["ALL"]:
        reasons.append(f"no clip could be checked ({len(files)} supported mocap files under {root})")
    for f, msg in failed:
        out.write(f"could not check: {msg}\n")
    if failed:
        reasons.append(f"{len(failed)} clip(s) could not be checked")
    ok = not reasons
    if not ok:
        out.write("failing: " + "; ".join(reasons) + "\n")
    out.write(f"{clips['ALL']} clips checked in {time.time() - t0:.1f} s; overall {'PASS' if ok else 'FAIL'}\n")
    if args.json is not None:
        doc = {"root": str(root), "overall": "PASS" if ok else "FAIL", "reasons": reasons, "tables": tables,
               "clips": [{**c, "anatomy": c["anatomy"].as_dict()} for c in per_clip],
               "failed": [{"file": str(f), "error": msg} for f, msg in failed]}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return 0 if ok else 1
