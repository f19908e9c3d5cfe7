"""Latency and CPU share of the live pipeline over real pseudo-terminals.

  python -m devtools.device_latency [--protocol witmotion|gaip|hipnuc] [--seconds 10] [--model PATH]

The simulator runs as a separate process (`python -m gaip_blender simulate`), so its CPU is not
counted. This process runs the Rig (reader threads + assembler) and, as the frame consumer, what a
live session does with every frame: apply a calibration and, with --model, push it into the
engine's online stream. Printed figures, over every frame whose newest sample arrived in the run:
- arrival -> frame published: from the read() that delivered the frame's newest sample;
- arrival -> consumer done: the same, up to the calibrated frame (and, with --model, the pose of
  frame t-5 returned by stream().push: the look-ahead itself is excluded, its compute is not);
- CPU share: this process's CPU time / wall time, in % of one core.
Not included: the Blender tick that applies the pose (timers fire at their own interval).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.devices.protocols import NAMES as PROTOCOLS


def _clip(path, seconds):
    t = np.arange(int(seconds * 60) + 60)[:, None, None] / 60.0
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    rng = np.random.default_rng(0)
    amp, freq = rng.normal(size=(1, 6, 3)), rng.uniform(0.3, 1.5, (1, 6, 3))
    np.savez(path, ori=axis_angle_to_matrix(amp * np.sin(2 * np.pi * freq * t)), acc=3 * np.cos(2 * np.pi * freq * t))


def measure(protocol="gaip", seconds=10.0, model=None, settle_s=1.0):
    from gaip_mocap.gaip_blender.calibration import Calibration
    from gaip_mocap.gaip_blender.devices.rig import Rig, specs_for_ports

    stream = None
    if model:
        from gaip_mocap.gaip_blender.engine import Engine
        stream = Engine(model).stream()
    rng = np.random.default_rng(1)
    from gaip_mocap.gaip_blender.devices.simulator import random_rotations
    calib = Calibration(tuple(f"s{i}" for i in range(6)), random_rotations(rng, 6), random_rotations(rng, 6),
                        np.zeros((6, 3)))
    done = []

    def consume(frame):
        ori, acc = calib.apply(frame.quat, frame.acc)
        if stream is not None:
            stream.push(ori.astype(np.float32), acc.astype(np.float32))
        done.append((frame.newest_arrival(), frame.t_emit, time.perf_counter(), bool(frame.valid.all())))

    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "clip.npz"
        _clip(clip, seconds + settle_s + 2)
        root = Path(__file__).resolve().parents[1]
        sim = subprocess.Popen([sys.executable, "-m", "gaip_blender", "simulate", str(clip), "--protocol", protocol,
                                "--json", "--no-calibration-phase", "--seed", "0"], cwd=root,
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            info = json.loads(sim.stdout.readline())
            paths = [p["path"] for p in info["ports"]]
            specs = specs_for_ports(protocol, paths)
            rig = Rig(specs, tuple(f"s{i}" for i in range(6)), on_frame=consume).start()
            time.sleep(settle_s)
            n0 = len(done)
            cpu0, wall0 = time.process_time(), time.perf_counter()
            time.sleep(seconds)
            cpu1, wall1 = time.process_time(), time.perf_counter()
            n1 = len(done)
            rig.stop()
        finally:
            sim.terminate()
            sim.wait(5)
    rows = np.array([d[:3] for d in done[n0:n1]])
    rows = rows[np.isfinite(rows[:, 0])]
    pub = (rows[:, 1] - rows[:, 0]) * 1e3
    cons = (rows[:, 2] - rows[:, 0]) * 1e3
    all_valid = np.mean([d[3] for d in done[n0:n1]])
    return {"protocol": protocol, "frames": int(len(rows)), "fps": len(rows) / (wall1 - wall0),
            "all_fresh_pct": 100 * all_valid,
            "publish_ms": {"p50": float(np.percentile(pub, 50)), "p99": float(np.percentile(pub, 99)),
                           "max": float(pub.max())},
            "consumer_ms": {"p50": float(np.percentile(cons, 50)), "p99": float(np.percentile(cons, 99)),
                            "max": float(cons.max())},
            "cpu_pct_of_one_core": 100 * (cpu1 - cpu0) / (wall1 - wall0), "model": model,
            "cpus": os.cpu_count()}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m devtools.device_latency", description=__doc__.split("\n")[0])
    p.add_argument("--protocol", choices=PROTOCOLS, default="gaip")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--model", default=None, help="ONNX model: include the engine's online push")
    a = p.parse_args(argv)
    r = measure(a.protocol, a.seconds, a.model)
    print(f"{r['protocol']}: {r['frames']} frames at {r['fps']:.1f} fps, all six fresh in {r['all_fresh_pct']:.1f} %")
    for k in ("publish_ms", "consumer_ms"):
        v = r[k]
        print(f"  arrival -> {k[:-3]:9s} p50 {v['p50']:.3f} ms  p99 {v['p99']:.3f} ms  max {v['max']:.3f} ms")
    print(f"  CPU: {r['cpu_pct_of_one_core']:.1f} % of one core (rig readers + assembler + consumer"
          f"{' + engine' if r['model'] else ''}; {r['cpus']} cores on this machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
