"""Choose the fusion's foot_weight (gaip_blender.root_motion) for a trained translation checkpoint.

    python -m models.translation_fusion --checkpoint runs/translation/best.pt [--cache cache/corpus]
           [--weights 1,0.95,0.9,0.85,0.8] [--max-skate 1.0] [--report-holdout]

On the walking and running clips of the training split (never the held-out, validation or cross-lab
ones, which the figures are reported on), for each foot_weight: drift and foot skating of the fused
trajectory (mocap_data.translation_metrics). The choice is the weight with the lowest drift whose foot
skating stays at or under --max-skate cm/s (a margin under the 2 cm/s target); 1.0 (TransPose's plain
fusion) when none does better. Pass it to models.translation_export --foot-weight. --report-holdout also
prints the grid on the held-out walking and running clips (translation_data.HOLDOUT_PREFIXES), after the
choice and without taking part in it: the trade between drift and skating where the figures are reported.
"""
import argparse
import sys

import numpy as np
import torch

from gaip_mocap.gaip_blender import root_motion
from gaip_mocap.mocap_data import translation_metrics as TM
from gaip_mocap.mocap_data.activity import LOCOMOTION, activity_of

from .data import read_cache
from .translation_data import is_holdout, prepare
from .translation_train import predict
from .translation_export import load_checkpoint


def grid(net, clips, weights, fps=60.0):
    """{weight: aggregate metrics} of the fused trajectories of prepared clips."""
    preds = [(c, *predict(net, c)) for c in clips]
    out = {}
    for w in weights:
        rows = [TM.sequence_metrics(root_motion.take_translation(contact, v, c["joints"], fps, foot_weight=w),
                                    c["joints"], c["true_joints"], fps) for c, contact, v in preds]
        out[w] = TM.aggregate(rows)
    return out


def choose(results, max_skate):
    ok = [w for w, a in results.items() if a["foot_skate_cm_s"] and a["foot_skate_cm_s"]["mean"] <= max_skate]
    return min(ok, key=lambda w: results[w]["drift_pct"]["mean"]) if ok else 1.0


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    ap = argparse.ArgumentParser(prog="python -m models.translation_fusion", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--pose-model", default="models/gaip.onnx")
    ap.add_argument("--weights", default="1,0.95,0.9,0.85,0.8")
    ap.add_argument("--max-skate", type=float, default=1.0)
    ap.add_argument("--report-holdout", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    graph, _ = load_checkpoint(args.checkpoint)
    engine = Engine(args.pose_model, translation=False, smooth=0)  # the joints the fusion gets at run time
    clips = [prepare(c, engine) for c in read_cache(args.cache, "train")
             if not is_holdout(c) and activity_of(c.get("file", "")) in LOCOMOTION]
    results = grid(graph.net, clips, [float(w) for w in args.weights.split(",")])
    for w, a in results.items():
        print(f"foot_weight {w:.2f}: " + ", ".join(f"{k} {a[k]['mean']:.2f}" for k in TM.KEYS if a[k]))
    best = choose(results, args.max_skate)
    print(f"{len(clips)} training walking/running clips; chosen foot_weight {best:g} (lowest drift with foot "
          f"skating <= {args.max_skate:g} cm/s)")
    if args.report_holdout:
        held = [prepare(c, engine) for c in read_cache(args.cache, "train")
                if is_holdout(c) and not c.get("mirrored") and activity_of(c.get("file", "")) in LOCOMOTION]
        print(f"held-out walking/running ({len(held)} clips; not part of the choice):")
        for w, a in grid(graph.net, held, [float(w) for w in args.weights.split(",")]).items():
            print(f"  foot_weight {w:.2f}: " + ", ".join(f"{k} {a[k]['mean']:.2f}" for k in TM.KEYS if a[k]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
