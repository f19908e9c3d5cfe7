"""Where online foot skating comes from: the online root fusion re-run with one part swapped for its
offline counterpart at a time, on a split of the corpus cache (the foot lock off: this takes the fusion apart).

    python -m gaip_mocap.devtools.skate_sources [--cache cache/corpus_dm] [--split val] [--model models/gaip.onnx]

Rows (foot_skate_cm_s, mean over the split's clips, mocap_data.translation_metrics): online and offline as
the engine solves them; online with the offline contacts; with the offline velocity; with the offline
contacts and velocity (so only the online pose differs); and the online contacts and velocity on the
offline pose. Each swapped row is fused and planted exactly as Engine.solve does (root_motion).
"""
import argparse
import sys

import numpy as np


def rows_for_clip(engine, clip):
    from gaip_mocap.gaip_blender import root_motion as RM
    from gaip_mocap.mocap_data import translation_metrics as TM
    tm = engine.translation
    ori, acc, _ = engine._prepare(clip["ori"], clip["acc"], None)
    true = np.asarray(clip["joints"], np.float64)
    _, j_off, c_off, v_off = engine._offline(ori, acc, tm)
    _, j_on, c_on, v_on, _ = engine._online(ori, acc, tm)
    off, on = engine.solve(ori, acc), engine.solve(ori, acc, mode="online")
    keyed_on = on.joints   # the blended and smoothed online pose's own joints (the lock is off here)

    def fused(contact, velocity, root_joints, keyed):
        trans = RM.take_translation(contact, velocity, root_joints, engine.fps, False, tm.low, tm.high, tm.foot_weight,
                                    tm.stride_gain)
        trans = RM.planted(trans, contact, keyed, root_joints, tm.low, tm.high, tm.foot_weight)
        return TM.sequence_metrics(trans, keyed, true, engine.fps)["foot_skate_cm_s"]

    return {
        "online (as solved)": TM.sequence_metrics(on.trans, on.joints, true, engine.fps)["foot_skate_cm_s"],
        "offline (as solved)": TM.sequence_metrics(off.trans, off.joints, true, engine.fps)["foot_skate_cm_s"],
        "online, offline contacts": fused(c_off, v_on, j_on, keyed_on),
        "online, offline velocity": fused(c_on, v_off, j_on, keyed_on),
        "online pose, offline contacts + velocity": fused(c_off, v_off, j_on, keyed_on),
        "offline pose, online contacts + velocity": fused(c_on, v_on, j_off, off.joints),
    }


def main(argv=None):
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.models.data import read_cache
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.skate_sources", description=__doc__.split("\n")[0])
    ap.add_argument("--cache", default="cache/corpus_dm")
    ap.add_argument("--split", default="val")
    ap.add_argument("--model", default="models/gaip.onnx")
    args = ap.parse_args(argv)
    engine = Engine(args.model, threads=1, foot_lock=False)   # it takes the root fusion apart, not the legs
    if engine.translation is None:
        raise SystemExit(f"{args.model}: {engine.translation_note}")
    per = [rows_for_clip(engine, c) for c in read_cache(args.cache, args.split)]
    print(f"foot skating, cm/s, mean over {len(per)} {args.split} clips (smoothing {engine.smooth:g}):")
    for key in per[0]:
        vals = [p[key] for p in per if p[key] is not None]
        print(f"  {key:<42} {np.mean(vals):6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
