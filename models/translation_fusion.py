"""Choose the fusion's foot_weight, stride_gain (gaip_blender.root_motion) and zupt_strength
(gaip_blender.stride_scale) for a translation checkpoint.

    python -m models.translation_fusion (--checkpoint runs/translation/best.pt | --onnx models/translation.onnx)
           [--cache cache/corpus]
           [--weights 1,0.95,0.9,0.85,0.8] [--max-skate 1.0] [--report-holdout]
           [--foot-lock] [--max-angle-cost DEG] [--gains 1,1.04,1.08] [--anchor STRENGTH]
           [--zupt 0,0.5,1] [--guard val,crosslab_select] [--max-guard-rise 0.5]
           [--zupt-gains 1,1.04,1.08] [--zupt-max-miss none,0.5] [--select crosslab_select] [--skate-ceiling 0]
           [--zupt-horizons 0.6,1,3] [--level 0.75:0.1]

On the walking and running clips of the training split (never the held-out, validation or cross-lab
ones, which the figures are reported on), for each foot_weight: drift and foot skating of the fused
trajectory (mocap_data.translation_metrics). The choice is the weight with the lowest drift whose foot
skating stays at or under --max-skate cm/s (a margin under the 2 cm/s target); 1.0 (TransPose's plain
fusion) when none does better. Pass it to models.translation_export --foot-weight. --report-holdout also
prints the grid on the held-out walking and running clips (translation_data.HOLDOUT_PREFIXES), after the
choice and without taking part in it: the trade between drift and skating where the figures are reported.
--foot-lock scores the feet after gaip_blender.foot_lock (as a bake keys them: the lock plants what the
fusion leaves sliding, so a lower weight may pay off) and adds its angle cost, the mean global joint angle
error of the locked legs' pose minus the unlocked one's (mocap_data.metrics, degrees); the choice then
also needs that cost at or under --max-angle-cost. --gains adds stride_gain to the grid (every weight with
every gain; the choice is then a pair, passed to models.translation_export as --foot-weight and
--stride-gain). --anchor fuses the root from the sensor-anchored pose's feet and locks that pose, as the
engine does when it anchors (gaip_blender.sensor_anchor); the translation graph still gets the graph's
own joints. --zupt adds the stride scaling's strength to the grid (gaip_blender.stride_scale, offline, after
the fusion and before the lock, as the engine runs it); the choice is then a triple, passed to
models.translation_export as --foot-weight, --stride-gain and --zupt-strength. --guard (with --onnx) also
solves the clips of those splits that are not walking or running as a bake does (gaip_blender.engine with its
defaults, the candidate's fusion), and a candidate then needs their mean drift and foot skating each at most
--max-guard-rise (percentage points, cm/s) above the same fusion without stride scaling, on every guard split:
the stride scaling is meant for gait, and must not push the root of other motion around.
--zupt-gains and --zupt-max-miss add the stride scaling's gain and gate (gaip_blender.stride_scale; "none": no
gate) to the grid; every key is then (weight, gain, zupt_strength, zupt_gain, zupt_max_miss), passed to
models.translation_export as --foot-weight, --stride-gain, --zupt-strength, --zupt-gain, --zupt-max-miss.
--select adds the walking and running clips of those splits (the selection actor: HDM05 bd) to what the choice
minimises: the mean drift of each split's walks, the training split's included, with equal weight per split
(a few selection clips against hundreds of training ones would otherwise count for nothing). --skate-ceiling
lets a guard split's foot skating rise by more than --max-guard-rise while it stays at or under that many cm/s
(0: the feet slide no more than the mocap's own feet do); its drift bound stays. --zupt-horizons adds the
stride scaling's offline horizon (s: how far from a frame the cycles it is scaled by may lie; stride_scale's
HORIZON_S otherwise) to the grid; every key is then a 6-tuple ending in it, passed to
models.translation_export as --zupt-horizon. --level STRENGTH:MAX_STEP scores every candidate with the step
leveling (gaip_blender.step_level) after the scaling, as a card with that leveling runs; the --guard solves go
through the engine, which uses the card's own.
"""
import argparse
import sys

import numpy as np
import torch

from gaip_mocap.gaip_blender import root_motion, step_level, stride_scale
from gaip_mocap.gaip_blender.fk import root_relative_joints
from gaip_mocap.gaip_blender.foot_lock import lock_take
from gaip_mocap.gaip_blender.sensor_anchor import check_strength
from gaip_mocap.mocap_data import translation_metrics as TM
from gaip_mocap.mocap_data.activity import LOCOMOTION, activity_of
from gaip_mocap.mocap_data.metrics import global_angle_errors

from .data import read_cache
from .translation_data import is_holdout, prepare
from .translation_eval import solved_means
from .translation_train import predict
from .translation_export import load_checkpoint


def onnx_predictor(model):
    """predict() through a translation graph (gaip_blender.translation.TranslationModel) instead of a
    checkpoint's network: the same (contact, velocity) of a whole clip, offline."""
    def run(clip):
        contact, velocity = model.run(clip["ori"][None], clip["acc"][None], clip["joints"][None])
        return contact[0], velocity[0]
    return run


def grid(net, clips, weights, fps=60.0, lock=False, gains=(1.0,), zupts=(0.0,), zupt_gains=None, max_misses=None,
         horizons=None, level=None):
    """{weight: aggregate metrics} of the fused trajectories of prepared clips ({(weight, gain): ...} when
    more than one gain, {(weight, gain, zupt_strength): ...} when more than one zupt strength,
    {(weight, gain, zupt_strength, zupt_gain, zupt_max_miss): ...} when zupt_gains or max_misses is given, and
    with zupt_horizon_s after them when horizons is given); with lock
    (clips prepared with keep_pose) the feet are the foot lock's and
    "angle_cost_deg" joins the metrics. net: a TranslationNet, or a callable clip -> (contact, velocity)
    (onnx_predictor)."""
    run = net if callable(net) and not isinstance(net, torch.nn.Module) else (lambda c: predict(net, c))
    preds = [(c, *run(c)) for c in clips]
    # the unlocked pose's angle error does not depend on the fusion: once per clip
    unlocked = [float(global_angle_errors(c["pose"], c["true_pose"]).mean()) if lock else None for c in clips]
    out = {}
    long_keys = zupt_gains is not None or max_misses is not None
    six = horizons is not None
    zupt_gains, max_misses = list(zupt_gains or [1.0]), list(max_misses or [None])
    for w, g, z, k, m, h in [(w, g, z, k, m, h) for w in weights for g in gains for z in zupts
                             for k in zupt_gains for m in max_misses for h in (horizons or [stride_scale.HORIZON_S])]:
        rows = []
        for (c, contact, v), base in zip(preds, unlocked):
            fused = c.get("fuse_joints", c["joints"])   # the anchored pose's, when the clips were anchored
            trans = root_motion.take_translation(contact, v, fused, fps, foot_weight=w, stride_gain=g)
            trans = stride_scale.take_translation(trans, fused, contact, c["ori"], c["acc"], fps, z, k, m, h)
            if level:   # (strength, max_step): the step leveling after the scaling, as the engine runs it
                trans = step_level.take_translation(trans, fused, contact, level[0], level[1])
            if not lock:
                rows.append(TM.sequence_metrics(trans, fused, c["true_joints"], fps))
                continue
            locked = lock_take(c["pose"], trans, contact)
            row = TM.sequence_metrics(trans, root_relative_joints(locked), c["true_joints"], fps)
            row["angle_cost_deg"] = float(global_angle_errors(locked, c["true_pose"]).mean()) - base
            rows.append(row)
        key = (w, g, z, k, m, h) if six else (w, g, z, k, m) if long_keys else (w, g, z) if len(zupts) > 1 \
            else w if len(gains) == 1 else (w, g)
        out[key] = TM.aggregate(rows, TM.KEYS + (("angle_cost_deg",) if lock else ()))
    return out


def _full(key):
    """(weight, gain, zupt_strength, zupt_gain, zupt_max_miss, zupt_horizon_s) of a triple, 5- or 6-tuple key."""
    return tuple(key) + (1.0, None, stride_scale.HORIZON_S)[len(key) - 3:]


def guard_rises(engine, clips_by_split, keys, absolute=None):
    """{key: {split: (drift rise, skate rise)}} for (weight, gain, zupt_strength[, zupt_gain, zupt_max_miss[, horizon]])
    keys: the mean drift (%) and foot skating (cm/s) of the clips, solved offline by engine with that fusion,
    minus the same with zupt 0. absolute: a dict that gets {key: {split: (drift, skate)}}, the means themselves."""
    tm = engine.translation
    means = {}
    plain = {(w, g, 0.0, 1.0, None, stride_scale.HORIZON_S) for w, g, *_ in keys}
    for w, g, z, k, miss, h in {_full(key) for key in keys} | plain:
        tm.foot_weight, tm.stride_gain, tm.zupt_strength, tm.zupt_gain, tm.zupt_max_miss = w, g, z, k, miss
        tm.zupt_horizon_s = h
        for split, clips in clips_by_split.items():
            means[(w, g, z, k, miss, h, split)] = np.array(solved_means(engine, clips))
    if absolute is not None:
        absolute.update({key: {sp: tuple(float(x) for x in means[_full(key) + (sp,)]) for sp in clips_by_split}
                         for key in keys})
    # a figure no clip of a split has (no window travels far enough for a drift) rises by nothing
    return {key: {sp: tuple(float(x) for x in np.nan_to_num(means[_full(key) + (sp,)]
                                                             - means[_full(key)[:2] + (0.0, 1.0, None, stride_scale.HORIZON_S, sp)]))
                  for sp in clips_by_split} for key in keys}


def _guard_ok(rises, max_rise, absolute=None, skate_ceiling=None):
    """Every split's drift rise at most max_rise, and its skate rise too unless the skate itself stays at or
    under skate_ceiling (absolute: that key's {split: (drift, skate)})."""
    for split, (drift_rise, skate_rise) in rises.items():
        if drift_rise > max_rise:
            return False
        if skate_rise > max_rise and not (skate_ceiling is not None and absolute is not None
                                          and absolute[split][1] <= skate_ceiling):
            return False
    return True


def choose(results, max_skate, max_angle_cost=None, rises=None, max_rise=None, objective=None, absolute=None,
           skate_ceiling=None):
    """rises: guard_rises' output; a key in it passes only when every rise is at most max_rise (the skate rise
    may be larger while that split's skate stays at or under skate_ceiling; absolute: guard_rises' means).
    objective: {key: drift to minimise} instead of results' own mean drift (--select)."""
    ok = [w for w, a in results.items() if a["foot_skate_cm_s"] and a["foot_skate_cm_s"]["mean"] <= max_skate
          and (max_angle_cost is None or a["angle_cost_deg"]["mean"] <= max_angle_cost)
          and (rises is None or _guard_ok(rises[w], max_rise, None if absolute is None else absolute[w],
                                          skate_ceiling))]
    if ok:
        return min(ok, key=lambda w: results[w]["drift_pct"]["mean"] if objective is None else objective[w])
    first = next(iter(results))   # none passes: TransPose's plain fusion
    return (1.0, 1.0, 0.0, 1.0, None, stride_scale.HORIZON_S)[:len(first)] if isinstance(first, tuple) else 1.0


def _line(w, a):
    keys = [k for k in TM.KEYS + ("angle_cost_deg",) if a.get(k)]
    name = f"foot_weight {w[0]:.2f} stride_gain {w[1]:.2f}" if isinstance(w, tuple) else f"foot_weight {w:.2f}"
    if isinstance(w, tuple) and len(w) > 2:
        name += f" zupt_strength {w[2]:.2f}"
    if isinstance(w, tuple) and len(w) > 3:
        name += f" zupt_gain {w[3]:.2f} zupt_max_miss {'none' if w[4] is None else format(w[4], 'g')}"
    if isinstance(w, tuple) and len(w) > 5:
        name += f" zupt_horizon_s {w[5]:g}"
    return name + ": " + ", ".join(f"{k} {a[k]['mean']:.2f}" for k in keys)


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    ap = argparse.ArgumentParser(prog="python -m models.translation_fusion", description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="a translation training checkpoint (runs/<name>/best.pt)")
    src.add_argument("--onnx", help="a translation graph with its card instead (e.g. models/translation.onnx): "
                                    "the same predictions, for choosing a fusion again without the checkpoint")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--pose-model", default="models/gaip.onnx")
    ap.add_argument("--weights", default="1,0.95,0.9,0.85,0.8")
    ap.add_argument("--max-skate", type=float, default=1.0)
    ap.add_argument("--report-holdout", action="store_true")
    ap.add_argument("--foot-lock", action="store_true", help="score the feet the foot lock keys")
    ap.add_argument("--max-angle-cost", type=float, default=0.3,
                    help="with --foot-lock: the largest angle cost (deg) a chosen weight may have")
    ap.add_argument("--gains", default="1", help="stride gains to try with every weight (default 1)")
    ap.add_argument("--anchor", type=check_strength, default=0.0, metavar="STRENGTH",
                    help="fuse from (and lock) the sensor-anchored pose, as the engine does at that strength "
                         "(gaip_blender.sensor_anchor; default 0: the graph's own joints, as for 1.3.0)")
    ap.add_argument("--zupt", default="0",
                    help="stride scaling strengths to try with every pair (gaip_blender.stride_scale; default 0)")
    ap.add_argument("--guard", default=None, metavar="SPLITS",
                    help="with --onnx and --zupt: splits whose clips other than walking and running bound the choice")
    ap.add_argument("--max-guard-rise", type=float, default=0.5,
                    help="with --guard: the largest rise in their drift (points) and foot skating (cm/s)")
    ap.add_argument("--zupt-gains", default=None,
                    help="stride scaling gains 1..1.5 to try (gaip_blender.stride_scale; keys become 5-tuples)")
    ap.add_argument("--zupt-max-miss", default=None,
                    help="stride scaling gates in m/s to try, 'none' for no gate (keys become 5-tuples)")
    ap.add_argument("--select", default=None, metavar="SPLITS",
                    help="also minimise the drift of these splits' walking and running clips (equal weight per split)")
    ap.add_argument("--skate-ceiling", type=float, default=None, metavar="CM_S",
                    help="with --guard: a guard split's skating may rise past --max-guard-rise while it stays <= this")
    ap.add_argument("--level", default=None, metavar="STRENGTH:MAX_STEP",
                    help="score every candidate with the step leveling at that setting (gaip_blender.step_level; "
                         "default: none); the --guard solves use the card's own")
    ap.add_argument("--zupt-horizons", default=None,
                    help="stride scaling horizons in s to try (gaip_blender.stride_scale; keys become 6-tuples)")
    args = ap.parse_args(argv)
    if args.guard and not (args.onnx and ("," in args.zupt or args.zupt_gains or args.zupt_max_miss
                                          or args.zupt_horizons)):
        ap.error("--guard needs --onnx (the engine runs the graph) and more than one stride scaling setting")
    torch.set_num_threads(2)
    if args.checkpoint:
        net = load_checkpoint(args.checkpoint)[0].net
    else:
        from gaip_mocap.gaip_blender.translation import TranslationModel
        net = onnx_predictor(TranslationModel(args.onnx, threads=1))
    engine = Engine(args.pose_model, translation=False, smooth=0, anchor=0)  # the joints the fusion gets at run time
    lock = args.foot_lock
    clips = [prepare(c, engine, lock, args.anchor) for c in read_cache(args.cache, "train")
             if not is_holdout(c) and activity_of(c.get("file", "")) in LOCOMOTION]
    weights = [float(w) for w in args.weights.split(",")]
    gains = [float(g) for g in args.gains.split(",")]
    zupts = [stride_scale.check_strength(z) for z in args.zupt.split(",")]
    zupt_gains = None if args.zupt_gains is None else [stride_scale.check_gain(k) for k in args.zupt_gains.split(",")]
    max_misses = None if args.zupt_max_miss is None else [
        None if m.strip().lower() == "none" else stride_scale.check_max_miss(m) for m in args.zupt_max_miss.split(",")]
    horizons = None if args.zupt_horizons is None else [
        stride_scale.check_horizon(h) for h in args.zupt_horizons.split(",")]
    level = None
    if args.level:
        try:
            strength, max_step = args.level.split(":")
            level = (step_level.check_strength(strength), step_level.check_max_step(max_step))
        except ValueError as err:
            ap.error(f"--level STRENGTH:MAX_STEP: {err}")
    scaling = dict(lock=lock, gains=gains, zupts=zupts, zupt_gains=zupt_gains, max_misses=max_misses,
                   horizons=horizons, level=level)
    results = grid(net, clips, weights, **scaling)
    objective, selected = None, {}
    if args.select:
        from .translation_eval import split_clips
        for sp in args.select.split(","):
            walks = [prepare(c, engine, lock, args.anchor) for c in split_clips(args.cache, sp)
                     if not c.get("mirrored") and activity_of(c.get("file", "")) in LOCOMOTION]
            selected[sp] = grid(net, walks, weights, **scaling)
        objective = {key: float(np.mean([results[key]["drift_pct"]["mean"]]
                                        + [sel[key]["drift_pct"]["mean"] for sel in selected.values()]))
                     for key in results}
    rises, absolute = None, {}
    if args.guard:
        from .translation_eval import split_clips
        guarded = Engine(args.pose_model, translation=args.onnx)
        others = {sp: [c for c in split_clips(args.cache, sp) if not c.get("mirrored")
                       and activity_of(c.get("file", "")) not in LOCOMOTION] for sp in args.guard.split(",")}
        rises = guard_rises(guarded, others, list(results), absolute)
    for w, a in results.items():
        print(_line(w, a) + "".join(f"; {sp} drift {sel[w]['drift_pct']['mean']:.2f}" for sp, sel in selected.items())
              + ("" if objective is None else f"; objective {objective[w]:.2f}")
              + ("" if rises is None else "; guard rise (drift, skate): " + ", ".join(
                  f"{sp} {d:+.2f} / {k:+.2f} (skate {absolute[w][sp][1]:+.2f})" for sp, (d, k) in rises[w].items())))
    best = choose(results, args.max_skate, args.max_angle_cost if lock else None, rises, args.max_guard_rise,
                  objective, absolute if rises else None, args.skate_ceiling)
    chosen = f"foot_weight {best[0]:g}, stride_gain {best[1]:g}" if isinstance(best, tuple) else f"foot_weight {best:g}"
    if isinstance(best, tuple) and len(best) > 2:
        chosen += f", zupt_strength {best[2]:g}"
    if isinstance(best, tuple) and len(best) > 3:
        chosen += f", zupt_gain {best[3]:g}, zupt_max_miss {'none' if best[4] is None else format(best[4], 'g')}"
    if isinstance(best, tuple) and len(best) > 5:
        chosen += f", zupt_horizon_s {best[5]:g}"
    print(f"{len(clips)} training walking/running clips; chosen {chosen} (lowest drift with foot "
          f"skating <= {args.max_skate:g} cm/s" + (f" after the foot lock, angle cost <= {args.max_angle_cost:g} deg"
                                                   if lock else "")
          + (f", guard rises <= {args.max_guard_rise:g} on {args.guard}" if rises else "")
          + (f" (skating may rise while <= {args.skate_ceiling:g} cm/s)" if rises and args.skate_ceiling is not None
             else "")
          + (f"; drift averaged with {args.select}'s walking/running" if args.select else "") + ")")
    if args.report_holdout:
        held = [prepare(c, engine, lock, args.anchor) for c in read_cache(args.cache, "train")
                if is_holdout(c) and not c.get("mirrored") and activity_of(c.get("file", "")) in LOCOMOTION]
        print(f"held-out walking/running ({len(held)} clips; not part of the choice):")
        for w, a in grid(net, held, weights, **scaling).items():
            print("  " + _line(w, a))
    return 0


if __name__ == "__main__":
    sys.exit(main())
