"""Print the engine's figures for one model: chunking error and speed, offline and online.

  python -m devtools.engine_check [MODEL.onnx] [--take FILE] [--frames N] [--contexts 16,32,64]

Offline: frames/s of the whole take in one run and of the chunked, batched path, and the mean joint
angle (degrees) between the chunked and the whole-take result for each overlap (`context`); the
engine's own setting (the card's `inference` block, else the engine defaults) must stay under 0.1 deg.
Online: per-push latency p50/p99 of Engine.stream().
Input: an IMU file (any importer format), --example (the example take played forwards and backwards,
the bench's input), else a smooth synthetic six-sensor take.
"""
import argparse
import time

import numpy as np

from gaip_mocap.gaip_blender.engine import Engine, chunk_plan
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle


def synthetic_take(num_frames, seed=0):
    """Smooth six-sensor input: ori (T,6,3,3), acc (T,6,3); pelvis upright, limbs swinging."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)[:, None, None] / 60.0
    freq = rng.uniform(0.3, 1.5, (6, 3))
    aa = rng.uniform(0.2, 0.8, (6, 3)) * np.sin(2 * np.pi * freq * t + rng.uniform(0, 6, (6, 3)))
    acc = 2.0 * np.cos(2 * np.pi * freq * t * 1.3)
    return axis_angle_to_matrix(aa), acc


def _timed(fn, *args):
    start = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - start


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m devtools.engine_check", description=__doc__.split("\n\n")[0])
    p.add_argument("model", nargs="?", default=None, help="model .onnx (default models/gaip.onnx)")
    p.add_argument("--take", default=None, help="IMU file to run (default: synthetic)")
    p.add_argument("--frames", type=int, default=7200, help="synthetic take length (default 7200 = 2 min)")
    p.add_argument("--example", action="store_true", help="the example take ping-ponged (bench input)")
    p.add_argument("--contexts", default="32,64,128", help="overlaps to compare")
    p.add_argument("--pushes", type=int, default=1000, help="online pushes to time")
    args = p.parse_args(argv)
    if args.take:
        from gaip_mocap.gaip_blender.importers import load_imu_file

        rec = load_imu_file(args.take)
        ori, acc = rec.require_calibrated(), rec.acc
    elif args.example:
        from gaip_mocap.mocap_data.bench_input import motion_frames
        ori, acc = motion_frames(args.frames)
    else:
        ori, acc = synthetic_take(args.frames)
    whole_engine = Engine(args.model, chunk=len(ori) + 1)
    tuned = Engine(args.model)
    print(f"model {whole_engine.card.get('name')} {whole_engine.card.get('version')}: verified; "
          f"{len(ori)} frames, 1 thread")
    whole, dt = _timed(whole_engine.solve_offline, ori, acc)
    print(f"offline whole take      : {len(ori) / dt:8.0f} frames/s")
    source = "model card" if whole_engine.card.get("inference") else "engine defaults"
    for ctx in sorted({int(c) for c in args.contexts.split(",")} | {tuned.context}):
        eng = Engine(args.model, chunk=tuned.chunk, context=ctx, batch=tuned.batch)
        eng.solve_offline(ori[:600], acc[:600])
        chunked, dt = _timed(eng.solve_offline, ori, acc)
        err = float(np.degrees(geodesic_angle(chunked, whole)).mean())
        mark = f" (the engine's, from the {source})" if ctx == tuned.context else ""
        windows = len(chunk_plan(len(ori), tuned.chunk, ctx))
        print(f"offline chunk {tuned.chunk} ctx {ctx:3d} batch {tuned.batch} ({windows} windows): "
              f"{len(ori) / dt:8.0f} frames/s, mean angle vs whole {err:.4f} deg{mark}")
    stream = whole_engine.stream()
    times = []
    for t in range(min(args.pushes, len(ori))):
        start = time.perf_counter()
        stream.push(ori[t], acc[t])
        times.append(time.perf_counter() - start)
    lat = np.array(times[10:]) * 1e3
    print(f"online push             : p50 {np.percentile(lat, 50):.3f} ms, p99 {np.percentile(lat, 99):.3f} ms "
          f"({len(lat)} pushes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
