"""Export a trained translation checkpoint to ONNX, write its card and link it from the pose card.

    python -m models.translation_export --checkpoint runs/translation/best.pt [--out models/translation.onnx]
           [--pose-card models/gaip.json] [--version 1.0.0] [--foot-weight W] [--stride-gain G] [--cache DIR]
           [--no-metrics] [--no-link] [--card-only] [--fusion-anchor STRENGTH] [--zupt-strength Z]
           [--joints-sigma S] [--root-sigma S] [--zupt-gain K] [--zupt-max-miss M] [--zupt-online]
           [--zupt-horizon S] [--level-strength L] [--level-max-step M]

The graph is models/translation_graph.LeanTranslationGraph (the same function as
translation_net.TranslationGraph with the input features folded into the first layer: fewer, cheaper
nodes; --torch-graph exports TranslationGraph as it is) through torch.onnx.export (opset 17, dynamic B
and T); parity with TranslationGraph is checked on random input at batch 2 and 1; the card (models/translation.json) holds the I/O spec (gaip_blender.translation.CONTRACT), the
fusion thresholds, the training command/config/commit, the pose model the network was trained on,
the parity torch vs onnxruntime, and, unless --no-metrics, the figures of models.translation_eval
(validation, held-out and cross-lab clips, offline and online, per activity, beside the baselines;
with metrics.trained_on per split, and the cross-lab actors it did not train on as crosslab_report).
--no-link leaves the pose card alone; otherwise it gains "translation": {"onnx_file", "sha256"}.
--card-only keeps the --out graph byte for byte (no checkpoint needed) and rewrites its card with a new
fusion and fresh metrics, the training record carried over. --foot-weight and --stride-gain go into the
card's fusion block (choose them with python -m
models.translation_fusion; the metrics are then scored with them, as a bake runs: output smoothing and the
foot lock at the engine's defaults). --zupt-strength goes into it as zupt_strength (gaip_blender.stride_scale;
left out when 0, which is also what a card without it means), with --zupt-gain as zupt_gain (the factor on the
update's measured stride; left out when 1) and --zupt-max-miss as zupt_max_miss (m/s: cycles whose update misses by
more are not used; left out when not given: no gate) and --zupt-horizon as zupt_horizon_s (s: how far from a
frame the cycles it is scaled by may lie, offline; left out when not given: stride_scale.HORIZON_S); --zupt-online sets zupt_online: online solves and the
live stream scale too, from the cycles already known (gaip_blender.stride_stream). --level-strength goes in as
level_strength (gaip_blender.step_level: the small height steps between footsteps taken out of the root; left
out when 0), with --level-max-step as level_max_step_m (m; left out when not given: 0.1). --joints-sigma likewise goes in as joints_sigma:
the Gaussian (frames) the engine smooths the pose graph's joints with before this graph reads them
(gaip_blender.translation; left out when 0). --root-sigma goes in as root_sigma: the Gaussian (frames) an
offline solve smooths the fused root with before the foot lock (gaip_blender.engine; left out when 0).
"""
import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from gaip_mocap.gaip_blender.model_card import sha256_file, write_card
from gaip_mocap.gaip_blender.translation import check_fusion_sigma
from gaip_mocap.gaip_blender.root_motion import DEFAULT_FOOT_WEIGHT, DEFAULT_HIGH, DEFAULT_LOW, DEFAULT_STRIDE_GAIN
from gaip_mocap.gaip_blender.sensor_anchor import check_strength
from gaip_mocap.gaip_blender.step_level import DEFAULT_MAX_STEP_M
from gaip_mocap.gaip_blender.step_level import check_max_step as level_max_step
from gaip_mocap.gaip_blender.step_level import check_strength as level_strength
from gaip_mocap.gaip_blender.stride_scale import check_gain as stride_gain_check
from gaip_mocap.gaip_blender.stride_scale import check_horizon as stride_horizon
from gaip_mocap.gaip_blender.stride_scale import check_max_miss as stride_max_miss
from gaip_mocap.gaip_blender.stride_scale import check_strength as stride_strength

from .export import OPSET, trained_on
from .onnx_run import ort_session
from .translation_graph import LeanTranslationGraph
from .translation_net import TranslationGraph, TranslationNet

IO_SPEC = {
    "inputs": {"ori": "as the pose graph's", "acc": "as the pose graph's",
               "joints": "the pose graph's joints output for the same frames (root-relative, world-oriented, m)"},
    "outputs": {"contact": "probability that the left / right foot joint (10, 11) is on the ground",
                "velocity": "root (pelvis) velocity in m/s, SMPL world frame (+y up)"},
    "fusion": "gaip_blender/root_motion.py: supporting foot = the more likely one, weight "
              "clip((p - low) / (high - low), 0, 1) of the velocity that keeps it still",
}


JOINTS_SIGMA_CHOSEN_BY = ("python -m gaip_mocap.devtools.contact_sweep (val and HDM05 bd, clean and with noisy "
                          "sensors: the smallest sigma whose contact head under noise finds the ground at least as "
                          "well as it did on clean sensors without smoothing)")


ZUPT_ONLINE_CHOSEN_BY = ("python -m gaip_mocap.devtools.stride_online_sweep --horizons 0.5,0.6,0.75,1,1.25 (online "
                         "solves of the walking/running clips of the training split and HDM05 bd, equal weight per "
                         "split; the other motion of val and HDM05 bd as guards): the horizon "
                         "(stride_stream.CAUSAL_HORIZON_S, 0.75 s) with the lowest walks' drift whose guards' drift "
                         "and foot skating rise by at most 0.5 over no online scaling")
LEVEL_CHOSEN_BY = ("python -m gaip_mocap.devtools.level_sweep --strengths 0.5,0.75,1 --max-steps 0.05,0.1,0.15 "
                   "(offline solves as a bake runs them: the lowest mean walking drift of the training split and "
                   "HDM05 bd, equal weight per split, whose foot lock angle cost on the training walks rises by "
                   "at most 0.1 deg and whose guards, the other motion of val and HDM05 bd, rise by at most 0.5 "
                   "in drift and in foot skating unless it stays <= 0 cm/s)")
ROOT_SIGMA_CHOSEN_BY = ("python -m gaip_mocap.devtools.root_sweep --sigmas 0,1,1.5,2,3 (val and HDM05 bd, "
                        "clean sensors: the largest sigma at which the offline root's acceleration RMS stays at or "
                        "above the ground truth's: as smooth as the real motion, not smoother)")


def load_checkpoint(path):
    st = torch.load(path, map_location="cpu", weights_only=False)
    net = TranslationNet(st["cfg"]["model"])
    net.load_state_dict(st["model"])
    net.eval()
    return TranslationGraph(net).eval(), st


def export_onnx(graph, out_path):
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    ori = torch.eye(3).expand(2, 30, 6, 3, 3).contiguous()
    acc = torch.zeros(2, 30, 6, 3)
    joints = torch.zeros(2, 30, 24, 3)
    dyn = {0: "B", 1: "T"}
    with torch.no_grad(), warnings.catch_warnings():  # the legacy exporter's deprecation and GRU tracer notes
        warnings.simplefilter("ignore")                   # (parity at batch 1 and 2 is checked after export)
        torch.onnx.export(graph, (ori, acc, joints), str(out_path), input_names=["ori", "acc", "joints"],
                          output_names=["contact", "velocity"], opset_version=OPSET,
                          dynamic_axes={k: dyn for k in ("ori", "acc", "joints", "contact", "velocity")},
                          dynamo=False)
    return out_path


def random_inputs(rng, batch, frames):
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    ori = axis_angle_to_matrix(rng.normal(size=(batch, frames, 6, 3))).astype(np.float32)
    acc = rng.normal(scale=3.0, size=(batch, frames, 6, 3)).astype(np.float32)
    joints = rng.normal(scale=0.4, size=(batch, frames, 24, 3)).astype(np.float32)
    return ori, acc, joints


def parity(graph, sess, ori, acc, joints):
    with torch.no_grad():
        tc, tv = graph(torch.from_numpy(ori), torch.from_numpy(acc), torch.from_numpy(joints))
    oc, ov = sess.run(["contact", "velocity"], {"ori": ori, "acc": acc, "joints": joints})
    return float(max(np.abs(tc.numpy() - oc).max(), np.abs(tv.numpy() - ov).max()))


def link_pose_card(pose_card, onnx_path):
    """Name the translation graph in the pose card (relative to the card's folder); rewrites only that key."""
    pose_card = Path(pose_card)
    card = json.loads(pose_card.read_text(encoding="utf-8"))
    rel = Path(onnx_path).resolve().relative_to(pose_card.resolve().parent)
    card["translation"] = {"onnx_file": rel.as_posix(), "sha256": sha256_file(onnx_path)}
    pose_card.write_text(json.dumps(card, indent=2) + "\n", encoding="utf-8")
    return card["translation"]


def metric_splits(cfg, cache):
    """The card's splits: validation, held-out, cross-lab; when the run trained on part of the cross-lab
    split (an HDM05 actor), also the part it did not train on (crosslab_report), the honest figure."""
    from .translation_eval import SPLITS
    return SPLITS + (("crosslab_report",) if trained_on(cfg, "crosslab", cache) else ())


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.translation_export", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", help="the trained checkpoint (required unless --card-only)")
    ap.add_argument("--card-only", action="store_true",
                    help="keep the --out graph as it is (the same network) and rewrite its card: the new fusion, "
                         "fresh metrics, the training record carried over from the card it has (its sha256 must match)")
    ap.add_argument("--fusion-anchor", type=check_strength, default=None, metavar="STRENGTH",
                    help="the sensor anchoring the fusion was chosen with (translation_fusion --anchor), for the card")
    ap.add_argument("--out", default="models/translation.onnx")
    ap.add_argument("--pose-card", default="models/gaip.json", help="the pose model's card to link from")
    ap.add_argument("--version", default="1.0.0")
    ap.add_argument("--cache", help="corpus cache for the metrics (default: the config's)")
    ap.add_argument("--no-metrics", action="store_true")
    ap.add_argument("--no-link", action="store_true", help="do not name the graph in the pose card")
    ap.add_argument("--torch-graph", action="store_true", help="export TranslationGraph as it is (not the lean form)")
    ap.add_argument("--foot-weight", type=float, default=DEFAULT_FOOT_WEIGHT,
                    help="share of the planted foot's velocity at full contact (default 1: TransPose's fusion)")
    ap.add_argument("--stride-gain", type=float, default=DEFAULT_STRIDE_GAIN,
                    help="scale of the planted foot's velocity (default 1)")
    ap.add_argument("--zupt-strength", type=stride_strength, default=0.0, metavar="Z",
                    help="stride scaling strength 0..1 (gaip_blender.stride_scale; default 0: off)")
    ap.add_argument("--zupt-gain", type=_checked(stride_gain_check), default=1.0, metavar="K",
                    help="with --zupt-strength: the factor on the stride the update measures, 1..1.5 (default 1)")
    ap.add_argument("--zupt-max-miss", type=_checked(stride_max_miss), default=None, metavar="M",
                    help="with --zupt-strength: leave out cycles whose update misses by more than M m/s "
                         "(default: no gate)")
    ap.add_argument("--zupt-horizon", type=_checked(stride_horizon), default=None, metavar="S",
                    help="with --zupt-strength: the offline scaling uses the cycles within S seconds of a frame "
                         "(default: gaip_blender.stride_scale.HORIZON_S)")
    ap.add_argument("--zupt-online", action="store_true",
                    help="with --zupt-strength: scale online solves and the live stream too (gaip_blender.stride_stream)")
    ap.add_argument("--level-strength", type=_checked(level_strength), default=0.0, metavar="L",
                    help="step leveling strength 0..1 (gaip_blender.step_level; default 0: off)")
    ap.add_argument("--level-max-step", type=_checked(level_max_step), default=None, metavar="M",
                    help="with --level-strength: height steps of M m and more are kept "
                         f"(default {DEFAULT_MAX_STEP_M:g})")
    ap.add_argument("--joints-sigma", type=_checked(check_fusion_sigma), default=0.0, metavar="S",
                    help="smooth the joints this graph reads by S frames (gaip_blender.translation; default 0: off)")
    ap.add_argument("--root-sigma", type=_checked(check_fusion_sigma), default=0.0, metavar="S",
                    help="smooth the offline root by S frames before the foot lock (default 0: off)")
    ap.add_argument("--chosen-by", default=None,
                    help="how foot_weight, stride_gain and zupt_strength were chosen (for the card)")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    if args.card_only:
        return card_only(args, argv)
    if not args.checkpoint:
        ap.error("--checkpoint is required (or --card-only to rewrite the card of an existing graph)")
    graph, st = load_checkpoint(args.checkpoint)
    out = export_onnx(graph if args.torch_graph else LeanTranslationGraph(graph.net).eval(), args.out)
    sess = ort_session(out)
    rng = np.random.default_rng(0)
    par = {"random": parity(graph, sess, *random_inputs(rng, 2, 64)),
           "random_batch1": parity(graph, sess, *random_inputs(rng, 1, 26))}
    if max(par.values()) > 1e-4:
        raise SystemExit(f"{out} does not reproduce {args.checkpoint}: parity {par} (max abs diff > 1e-4)")
    run_json = Path(args.checkpoint).parent / "run.json"
    run = json.loads(run_json.read_text()) if run_json.exists() else {}
    cfg = st["cfg"]
    extra = {
        "kind": "translation",
        "description": "root translation: foot contacts + root velocity (TransPose-style fusion), "
                       "models/translation_net.py; docs/dev-interfaces.md",
        "bytes": out.stat().st_size, "io": IO_SPEC,
        "fusion": fusion_block(args),
        "command": run.get("command"), "commit": run.get("git_commit"),
        "training": {"command": run.get("command"), "config": cfg, "config_path": run.get("config_path"),
                     "git_commit": run.get("git_commit"), "steps": st["step"],
                     "wall_time_min": round(st["elapsed_s"] / 60, 1), "checkpoint": str(args.checkpoint),
                     "resume": "rerun the command without --fresh (last.pt beside the checkpoint)",
                     "torch": torch.__version__, "threads": cfg.get("threads"),
                     "pose_model": {"file": run.get("pose_model"), "sha256": run.get("pose_model_sha256")},
                     "clips": {k: run.get(k) for k in ("train_clips", "train_frames", "val_clips", "holdout_clips")}},
        "export": {"command": "python -m models.translation_export " + " ".join(argv if argv is not None else sys.argv[1:]),
                   "parity_max_abs_diff": par,
                   "graph": "translation_net.TranslationGraph" if args.torch_graph else "translation_graph.LeanTranslationGraph"},
    }
    write_and_score(args, out, cfg, extra)
    print(f"parity torch vs onnxruntime (max abs diff): {par}")
    return 0


def fusion_block(args):
    block = {"low": DEFAULT_LOW, "high": DEFAULT_HIGH, "foot_weight": args.foot_weight, "stride_gain": args.stride_gain,
             "foot_weight_chosen_by": args.chosen_by or (
                 f"python -m models.translation_fusion --checkpoint {args.checkpoint} "
                 "(training split's walking/running clips: lowest drift with foot skating <= 1 cm/s)"
                 if args.foot_weight != DEFAULT_FOOT_WEIGHT else "TransPose's plain fusion")}
    if args.fusion_anchor is not None:
        block["chosen_with_anchor"] = args.fusion_anchor
    if args.zupt_strength:
        block["zupt_strength"] = args.zupt_strength
        if getattr(args, "zupt_gain", 1.0) != 1.0:
            block["zupt_gain"] = args.zupt_gain
        if getattr(args, "zupt_max_miss", None) is not None:
            block["zupt_max_miss"] = args.zupt_max_miss
        if getattr(args, "zupt_horizon", None) is not None:
            block["zupt_horizon_s"] = args.zupt_horizon
        if getattr(args, "zupt_online", False):
            block["zupt_online"] = True
            block["zupt_online_chosen_by"] = ZUPT_ONLINE_CHOSEN_BY
    if getattr(args, "level_strength", 0.0):
        block["level_strength"] = args.level_strength
        if getattr(args, "level_max_step", None) is not None:
            block["level_max_step_m"] = args.level_max_step
        block["level_chosen_by"] = LEVEL_CHOSEN_BY
    if args.joints_sigma:
        block["joints_sigma"] = args.joints_sigma
        block["joints_sigma_chosen_by"] = JOINTS_SIGMA_CHOSEN_BY
    if args.root_sigma:
        block["root_sigma"] = args.root_sigma
        block["root_sigma_chosen_by"] = ROOT_SIGMA_CHOSEN_BY
    return block


def _checked(check):
    """An argparse type from a ValueError-raising check."""
    def parse(value):
        try:
            return check(value)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return parse


def write_and_score(args, out, cfg, extra):
    """Write the card, link it, score it (unless --no-metrics) and write it again with the metrics."""
    card_path = out.with_suffix(".json")
    write_card(out, card_path, version=args.version, name="translation", fps=60, **extra)
    if not args.no_link:
        print(f"linked from {args.pose_card}: {link_pose_card(args.pose_card, out)}")
    if not args.no_metrics:
        from .translation_eval import evaluate_cache
        t0 = time.time()
        cache = args.cache or cfg["data"]["cache"]
        pose_onnx = Path(args.pose_card).with_suffix(".onnx")
        splits = metric_splits(cfg, cache)
        extra["metrics"] = evaluate_cache(pose_onnx, out, cache, splits=splits)
        extra["metrics"]["trained_on"] = {sp: sp != "holdout" and trained_on(cfg, sp, cache) for sp in splits}
        pose_cfg = (json.loads(Path(args.pose_card).read_text()).get("training") or {}).get("config")
        if pose_cfg and "data" in pose_cfg:   # the pose model's joints feed the network: what did it see?
            extra["metrics"]["pose_trained_on"] = {
                sp: trained_on(pose_cfg, "train" if sp == "holdout" else sp, cache) for sp in splits}
        extra["metrics"]["seconds"] = round(time.time() - t0, 1)
        write_card(out, card_path, version=args.version, name="translation", fps=60, **extra)
    print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB, sha256 {sha256_file(out)[:12]}...) and {card_path}")


def card_only(args, argv):
    """--card-only: the graph stays byte for byte; its card gets the new fusion and metrics."""
    out = Path(args.out)
    card_path = out.with_suffix(".json")
    if not out.is_file() or not card_path.is_file():
        raise SystemExit(f"--card-only needs {out} and its card {card_path}")
    old = json.loads(card_path.read_text())
    if old.get("sha256") != sha256_file(out):
        raise SystemExit(f"{card_path}: its sha256 is not {out}'s, so its training record is not this graph's")
    extra = {k: old[k] for k in ("kind", "description", "bytes", "io", "command", "commit", "training") if k in old}
    extra["fusion"] = fusion_block(args)
    extra["export"] = dict(old.get("export") or {})
    extra["export"]["graph_exported_by"] = extra["export"].get("graph_exported_by") or extra["export"].get("command")
    extra["export"]["command"] = "python -m models.translation_export " + " ".join(
        argv if argv is not None else sys.argv[1:])
    extra["export"]["card_rewritten_from"] = old.get("version")
    write_and_score(args, out, (old.get("training") or {}).get("config") or {}, extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
