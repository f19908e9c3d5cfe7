"""The benchmarks' input motion: the example take played forwards and backwards to any length (or,
without it, smooth random motion), so every speed figure runs on the same real-looking frames."""
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cmu94_indian_dance.gtake"


def motion_frames(num, rng_seed=0):
    """(ori (num,6,3,3), acc (num,6,3)) float32: the example take ping-ponged, or smooth random motion."""
    if EXAMPLE.is_file():
        from gaip_mocap.gaip_blender.importers import load_imu_file
        rec = load_imu_file(EXAMPLE)
        ori, acc = rec.require_calibrated(), rec.acc
    else:
        from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
        t = np.arange(600)[:, None, None] / 60.0
        rng = np.random.default_rng(rng_seed)
        aa = rng.uniform(0.3, 1.0, (6, 3)) * np.sin(2 * np.pi * rng.uniform(0.2, 1.5, (6, 3)) * t)
        ori, acc = axis_angle_to_matrix(aa), 3.0 * np.cos(4 * t + np.zeros((6, 3)))
    loop = np.concatenate([np.arange(len(ori)), np.arange(len(ori) - 2, 0, -1)])
    idx = loop[np.arange(num) % len(loop)]
    return ori[idx].astype(np.float32), acc[idx].astype(np.float32)
