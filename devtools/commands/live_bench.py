"""Latency and CPU share of the whole live path, in Blender (runs bpy in this process).

  python -m gaip_blender live-bench [--protocol gaip|witmotion|hipnuc] [--seconds 10] [--model MODEL.onnx]
         [--no-record] [--json]

The simulator streams over pseudo-terminals from a separate process (its CPU is not counted). This
process runs what Blender runs while capturing: a LiveSession (reader threads, rig assembler, take
writer, engine thread with the online stream) and, on the main thread, the live tick
(blender.live_tick.tick) applying each new pose to an SMPL armature, called the way bpy.app.timers
would call it: again after the interval it returns. Printed:
- arrival -> pose applied on the armature: from the read() that delivered the sample completing frame
  k to the end of the tick that set the bones to the pose it released (frame k-5: the model's 5-frame
  look-ahead is excluded, its compute is not). Pass: p99 <= 5 ms;
- arrival -> pose ready (engine done, before the tick) and the tick's own time when it applies a pose;
- CPU share: this process's CPU time / wall time, % of one core, at the rig's 60 Hz.
Not included: Blender's event loop granularity (its idle sleep of a few ms between timer checks) and
the viewport redraw, which do not exist under the bpy module.
--model: default models/gaip.onnx; when it is not there yet the tiny test model of devtools/tiny_model.py
is exported (needs torch) and the output says so: its figures are then NOT the shipped model's.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.devices.protocols import NAMES as PROTOCOLS

P99_LIMIT_MS = 5.0


def add_arguments(parser):
    parser.add_argument("--protocol", choices=PROTOCOLS, default="gaip")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured seconds (default 10)")
    parser.add_argument("--model", type=Path, default=None, help="ONNX model, card beside it (default: shipped)")
    parser.add_argument("--no-record", action="store_true", help="do not record a take while measuring")
    parser.add_argument("--engine-inline", action="store_true",
                        help="run the engine in the rig's assembler thread instead of its own thread")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON line too")


def resolve_model(model, tmp):
    """(model path, note): the given model, the shipped one, or the tiny test model."""
    from gaip_mocap.gaip_blender.model_card import DEFAULT_MODEL
    if model is not None:
        return Path(model), "given model"
    if DEFAULT_MODEL.is_file():
        return DEFAULT_MODEL, "shipped model models/gaip.onnx"
    from gaip_mocap.devtools.tiny_model import export_tiny_model
    onnx_path, _ = export_tiny_model(Path(tmp) / "tiny")
    return onnx_path, "TINY TEST MODEL (models/gaip.onnx is not there yet): not the shipped model's figures"


def _clip(path, seconds):
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    t = np.arange(int(seconds * 60) + 60)[:, None, None] / 60.0
    rng = np.random.default_rng(0)
    amp, freq = rng.normal(size=(1, 6, 3)), rng.uniform(0.3, 1.5, (1, 6, 3))
    np.savez(path, ori=axis_angle_to_matrix(amp * np.sin(2 * np.pi * freq * t)), acc=3 * np.cos(2 * np.pi * freq * t))


def measure(bpy, protocol, seconds, model_path, record=True, settle_s=1.5, engine_thread=True):
    from gaip_mocap.blender import armature, baking, live_runtime, live_tick
    from gaip_mocap.gaip_blender.calibration import Calibration
    from gaip_mocap.gaip_blender.devices.rig import specs_for_ports
    from gaip_mocap.gaip_blender.devices.simulator import random_rotations
    from gaip_mocap.gaip_blender.live import session as live
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    obj = armature.build_smpl_armature(bpy.context.scene.collection, "Bench")
    engine = baking.get_engine(str(model_path))
    rt = live_runtime.get()
    tick = live_tick.tick
    rng = np.random.default_rng(1)
    # any calibration times the same; the simulator's hidden truth is in the other process
    cal = Calibration(IMU_NAMES, random_rotations(rng, 6), random_rotations(rng, 6), np.zeros((6, 3)))
    root = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "clip.npz"
        _clip(clip, seconds + settle_s + 3)
        sim = subprocess.Popen([sys.executable, "-m", "gaip_blender", "simulate", str(clip), "--protocol", protocol,
                                "--json", "--no-calibration-phase", "--seed", "0"], cwd=root,
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            paths = [p["path"] for p in json.loads(sim.stdout.readline())["ports"]]
            specs = specs_for_ports(protocol, paths)
            sess = live.LiveSession(specs, engine=engine, calibration=cal, engine_thread=engine_thread).start()
            rt.reset()
            rt.session, rt.target = sess, obj.name
            tick_s = []

            def run_ticks(duration):
                end = time.perf_counter() + duration
                while time.perf_counter() < end:
                    before = rt.applied
                    t0 = time.perf_counter()
                    interval = tick(bpy.context)
                    if rt.applied != before:
                        tick_s.append(time.perf_counter() - t0)
                    time.sleep(interval)

            run_ticks(settle_s)
            if record:
                sess.record(Path(tmp) / "bench.gtake")
            sess.applied_latency.clear()
            sess.ready_latency.clear()
            sess.publish_latency.clear()
            sess.overhead_latency.clear()
            tick_s.clear()
            frames0 = sess.frames_seen
            cpu0, wall0 = time.process_time(), time.perf_counter()
            run_ticks(seconds)
            cpu1, wall1 = time.process_time(), time.perf_counter()
            frames = sess.frames_seen - frames0
            applied = list(sess.applied_latency)
            ready = list(sess.ready_latency)
            publish = list(sess.publish_latency)
            overhead = list(sess.overhead_latency)
            engine_s = list(sess.engine_seconds)
            rec = sess.stop()
            rt.reset()
        finally:
            sim.terminate()
            sim.wait(5)
    return {"protocol": protocol, "seconds": wall1 - wall0, "frames": frames, "fps": frames / (wall1 - wall0),
            "poses_applied": len(applied), "recorded_frames": rec.frames if rec is not None else 0,
            "applied_ms": live.latency_summary(applied), "ready_ms": live.latency_summary(ready),
            "publish_ms": live.latency_summary(publish),
            "overhead_ms": live.latency_summary(overhead),
            "tick_ms": live.latency_summary(tick_s), "engine_push_ms": live.latency_summary(engine_s),
            "cpu_pct_of_one_core": 100 * (cpu1 - cpu0) / (wall1 - wall0), "cpus": os.cpu_count()}


def run(args):
    from ..bpy_process import import_bpy
    bpy = import_bpy()
    with tempfile.TemporaryDirectory() as tmp:
        model, note = resolve_model(args.model, tmp)
        r = measure(bpy, args.protocol, args.seconds, model, record=not args.no_record,
                    engine_thread=not args.engine_inline)
        r["engine_thread"] = not args.engine_inline
    r["model"], r["model_note"] = str(model), note
    print(f"model: {note}; engine in {'its own thread' if r['engine_thread'] else 'the rig assembler thread'}")
    print(f"{r['protocol']}: {r['frames']} rig frames in {r['seconds']:.1f} s ({r['fps']:.1f} fps), "
          f"{r['poses_applied']} poses applied, {r['recorded_frames']} frames recorded")
    for key, what in (("applied_ms", "arrival -> pose applied on the armature"),
                      ("overhead_ms", "the same minus the engine's compute"),
                      ("publish_ms", "arrival -> rig frame published"),
                      ("ready_ms", "arrival -> pose ready (engine done)"),
                      ("engine_push_ms", "engine: calibrate + online push"),
                      ("tick_ms", "tick applying a pose")):
        v = r[key]
        if v is None:
            print(f"  {what}: no samples")
            continue
        print(f"  {what:42s} p50 {v['p50']:.3f} ms  p99 {v['p99']:.3f} ms  max {v['max']:.3f} ms  (n={v['n']})")
    print(f"  CPU share of the live pipeline at 60 Hz: {r['cpu_pct_of_one_core']:.1f} % of one core "
          f"(readers + rig + take writer + engine + tick; {r['cpus']} cores on this machine)")
    ok = r["applied_ms"] is not None and r["applied_ms"]["p99"] <= P99_LIMIT_MS
    print(f"  p99 arrival -> applied {'<=' if ok else '>'} {P99_LIMIT_MS:g} ms: {'PASS' if ok else 'FAIL'}")
    if args.json:
        print(json.dumps(r))
    return 0 if ok else 1
