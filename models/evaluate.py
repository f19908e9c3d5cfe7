"""Validation metrics of an exported model, through the product's own engine.

Offline = whole sequences (Engine.solve offline); online = the 20 past + current + 5 future window,
output at index 20 (gaip_blender.online_protocol, Engine.solve online). Metrics are
mocap_data.metrics (TransPose articulate definitions, docs/references.md#metrics): per-sequence means, then mean/std
over sequences.

    python -m models.evaluate --onnx models/gaip.onnx --cache cache/corpus [--split val]
"""
import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from gaip_mocap.mocap_data import metrics as M

from .data import read_cache, read_manifest


def manifest_summary(cache):
    """Minutes, clips, subjects, sources and licences per split of a corpus cache."""
    manifest = read_manifest(cache)
    out = {"cache": str(cache), "manifest_version": manifest.get("version"),
           "built": manifest.get("built"), "code_version": manifest.get("code_version"), "splits": {}}
    for split in sorted({c.get("split") for c in manifest["clips"]}):
        clips = [c for c in manifest["clips"] if c.get("split") == split and not c.get("mirrored")]
        out["splits"][split] = {
            "mirrored_copies": sum(1 for c in manifest["clips"]
                                   if c.get("split") == split and c.get("mirrored")),
            "clips": len(clips),
            "frames": int(sum(c.get("frames", 0) for c in clips)),
            "minutes": round(float(sum(c.get("minutes", 0.0) for c in clips)), 2),
            "subjects": sorted({str(c.get("subject")) for c in clips}),
            "sources": dict(Counter(str(c.get("source")) for c in clips)),
            "licences": dict(Counter(str(c.get("licence")) for c in clips)),
        }
    return out


def evaluate_clips(engine, clips, modes=("offline", "online")):
    res = {}
    for mode in modes:
        per_seq = []
        for clip in clips:
            pose = engine.solve(clip["ori"], clip["acc"], mode=mode).pose
            per_seq.append(M.sequence_metrics(pose, clip["pose"], fps=engine.fps))
        agg = M.aggregate(per_seq)
        res[mode] = {k: v for k, v in agg.items() if k != "mesh_cm"}
        res[mode]["mesh_cm"] = agg.get("mesh_cm")
    gt_jitter = [M.jitter_of_positions(M.joint_positions(c["pose"]), engine.fps) / 100 for c in clips]
    res["ground_truth_jitter"] = float(np.mean(gt_jitter))
    res["sequences"] = len(clips)
    res["frames"] = int(sum(len(c["pose"]) for c in clips))
    res["units"] = {"sip_deg": "deg", "ang_deg": "deg", "pos_cm": "cm", "jitter": "100 m/s^3",
                    "mesh_cm": "cm (null: no SMPL body model shipped)"}
    return res


def evaluate(onnx_path, card_path, cache, split="val"):
    from gaip_mocap.gaip_blender.engine import Engine
    engine = Engine(onnx_path, card_path, threads=2, smooth=0, foot_lock=False, anchor=0,
                    mirror=False)  # the network's own output
    clips = read_cache(cache, split)
    manifest = read_manifest(cache)
    if not clips:
        raise SystemExit(f"{cache}: no clips in split {split!r}")
    return {"split": split, "cache": str(cache), "cache_built": manifest.get("built"),
            "cache_code_version": manifest.get("code_version"), **evaluate_clips(engine, clips)}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.evaluate")
    ap.add_argument("--onnx", default="models/gaip.onnx")
    ap.add_argument("--card")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--split", default="val")
    args = ap.parse_args(argv)
    card = args.card or str(Path(args.onnx).with_suffix(".json"))
    print(json.dumps(evaluate(args.onnx, card, args.cache, args.split), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
