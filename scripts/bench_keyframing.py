"""Time the Blender side on a mocap-sized motion and print the figures.

    python scripts/bench_keyframing.py [--frames 3600]

Prints: SMPL->pose-bone conversion time, write_pose_action time (keys/s), and the worst pose-bone
head error against numpy FK over a sample of frames (metres).
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np



def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=3600)
    args = ap.parse_args(argv)
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-bench-")
    import bpy
    import gaip_mocap as ext
    from gaip_mocap.blender import armature, keyframing  # noqa: F401
    from gaip_mocap.gaip_blender import blender_space
    from gaip_mocap.gaip_blender.fk import forward_kinematics
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    arm = ext.blender.armature
    obj = arm.build_smpl_armature(bpy.context.scene.collection, "Bench", "smpl")
    rng = np.random.default_rng(0)
    local = axis_angle_to_matrix(rng.normal(scale=0.6, size=(args.frames, 24, 3)))
    trans = rng.normal(size=(args.frames, 3))

    t0 = time.perf_counter()
    amap = arm.ArmatureMap(obj)
    quats, loc = amap.convert(local, trans)
    t1 = time.perf_counter()
    frames = 1 + np.arange(args.frames, dtype=float)
    ext.blender.keyframing.write_pose_action(obj, "bench", quats, frames, root_locations=loc,
                                               root_bone=amap.root)
    t2 = time.perf_counter()
    keys = args.frames * (24 * 4 + 3)
    worst = 0.0
    _, pos = forward_kinematics(local, trans)
    for t in np.linspace(0, args.frames - 1, 20).astype(int):
        bpy.context.scene.frame_set(int(frames[t]))
        heads = np.array([np.array(obj.pose.bones[n].head) for n in amap.names])
        worst = max(worst, np.abs(heads - blender_space.smpl_to_blender(pos[t])).max())
    print(f"frames {args.frames}  keys {keys}")
    print(f"convert SMPL -> pose bones: {1000 * (t1 - t0):.1f} ms")
    print(f"write_pose_action: {1000 * (t2 - t1):.1f} ms ({keys / (t2 - t1) / 1e6:.2f} M keys/s)")
    print(f"worst head error vs numpy FK over 20 sampled frames: {worst:.2e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
