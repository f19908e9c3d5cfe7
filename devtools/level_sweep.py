"""Step leveling (gaip_blender.step_level): the strength and largest step the translation card's
fusion.level_strength and fusion.level_max_step_m were chosen with.

    python -m gaip_mocap.devtools.level_sweep [--model models/gaip.onnx] [--cache cache/corpus_dm]
           [--strengths 0.5,0.75,1] [--max-steps 0.05,0.1,0.15] [--select train,crosslab_select]
           [--guard val,crosslab_select] [--max-rise 0.5] [--max-angle-rise 0.1]
           [--report holdout,crosslab_report]

Every clip (mirrored copies left out) is solved as a bake solves it, offline and online, with the
translation card's fusion, first without leveling and then with each setting. Printed per setting and mode:
the mean drift (%) and end-height error (cm, predicted minus true height change over the clip) of the
walking and running clips of each --select split (the training split without its held-out clips) and
each --report split, the mean drift and foot skating (cm/s) of the other motion of each --guard split,
and, offline, the foot lock's angle cost on the first --select split's walks (mean global joint angle
error of the locked pose minus the unlocked one, degrees). The choice, on the offline figures: the lowest
mean drift over the --select splits (equal weight per split) among the settings whose angle cost rises at
most --max-angle-rise over no leveling (a third of translation_fusion's 0.3 deg budget for the whole lock)
and whose guard drift rises at most --max-rise, its guard skating too unless it stays at or under 0 cm/s
(stride_online_sweep.choose); none: off. The --report splits choose
nothing.
"""
import argparse
import sys

import numpy as np

from .stride_online_sweep import choose, clip_groups


def figures(engine, clips, mode, locked_cost=False):
    """(mean drift %, mean foot skate cm/s, mean end-height error cm, mean lock angle cost deg or NaN) of
    the clips solved in `mode`."""
    from gaip_mocap.mocap_data import translation_metrics as TM
    from gaip_mocap.mocap_data.metrics import global_angle_errors
    from gaip_mocap.models.translation_eval import solved_means

    def height_and_cost(clip, sol):
        pelvis = TM.world_joints(sol.trans, sol.joints)[:, 0]
        true = np.asarray(clip["joints"], np.float64)[:, 0]
        cost = float(global_angle_errors(sol.pose, clip["pose"]).mean()) - clip["_unlocked"] if locked_cost else None
        return {"height_cm": 100.0 * ((pelvis[-1, 1] - pelvis[0, 1]) - (true[-1, 1] - true[0, 1])),
                "lock_cost_deg": cost}

    return solved_means(engine, clips, mode, ("drift_pct", "foot_skate_cm_s", "height_cm", "lock_cost_deg"),
                        height_and_cost)


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.mocap_data.metrics import global_angle_errors
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.level_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--strengths", default="0.5,0.75,1")
    ap.add_argument("--max-steps", default="0.05,0.1,0.15")
    ap.add_argument("--select", default="train,crosslab_select")
    ap.add_argument("--guard", default="val,crosslab_select")
    ap.add_argument("--max-rise", type=float, default=0.5)
    ap.add_argument("--max-angle-rise", type=float, default=0.1)
    ap.add_argument("--report", default="holdout,crosslab_report")
    args = ap.parse_args(argv)
    engine = Engine(args.model, threads=1)
    unlocked_engine = Engine(args.model, threads=1, foot_lock=False)
    tm = engine.translation
    if tm is None:
        raise SystemExit(f"{args.model}: no translation model")

    select, report, guard = clip_groups(args.cache, args.select, args.report, args.guard)
    first = next(iter(select.values()))
    for clip in first:   # the unlocked pose's angle error does not depend on the leveling
        unlocked_engine.translation.level_strength = 0.0
        sol = unlocked_engine.solve(clip["ori"], clip["acc"])
        clip["_unlocked"] = float(global_angle_errors(sol.pose, clip["pose"]).mean())
    settings = [None] + [(float(s), float(d)) for s in args.strengths.split(",") for d in args.max_steps.split(",")]
    print("| leveling | mode | " + " | ".join(f"{sp} walks drift / height" for sp in select)
          + " | lock angle cost | " + " | ".join(f"{sp} other drift / skate" for sp in guard) + " | "
          + " | ".join(f"{sp} walks drift / height (report)" for sp in report) + " |")
    print("|---" * (3 + len(select) + len(guard) + len(report)) + "|")
    rows, base_cost = [], None
    for setting in settings:
        tm.level_strength, tm.level_max_step_m = (0.0, tm.level_max_step_m) if setting is None else setting
        for mode in ("offline", "online"):
            sel = {sp: figures(engine, c, mode, mode == "offline" and c is first) for sp, c in select.items()}
            grd = {sp: figures(engine, c, mode)[:2] for sp, c in guard.items()}
            rep = {sp: figures(engine, c, mode) for sp, c in report.items()}
            cost = sel[next(iter(sel))][3]
            if mode == "offline":
                base_cost = cost if setting is None else base_cost
                ok = setting is None or not cost - base_cost > args.max_angle_rise
                rows.append((setting, {sp: v[0] for sp, v in sel.items()},
                             grd if ok else {sp: (np.inf, np.inf) for sp in grd}))
            name = "off" if setting is None else f"{setting[0]:g}, {setting[1]:g} m"
            print(f"| {name} | {mode} | " + " | ".join(f"{v[0]:.2f} / {v[2]:+.1f}" for v in sel.values())
                  + f" | {cost:.2f} | " + " | ".join(f"{d:.2f} / {k:+.2f}" for d, k in grd.values()) + " | "
                  + " | ".join(f"{v[0]:.2f} / {v[2]:+.1f}" for v in rep.values()) + " |", flush=True)
    best = choose(rows, args.max_rise)
    print("chosen: " + ("off (no setting passes the bounds and beats it)" if best is None else
                        f"level_strength {best[0]:g}, level_max_step_m {best[1]:g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
