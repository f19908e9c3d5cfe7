"""docs/images/walk-trail.png: baked walks seen from above, the root's trail over the floor as Blender
evaluates the baked Action (blue) beside the ground truth (grey), with matplotlib.

    python scripts/render_translation_trail.py [--out docs/images/walk-trail.png] [--quick]

scripts/render_guide_images.py renders it too (`--only walk-trail`). Each clip (CLIPS, from the corpus
in /work/shared/data/mocap) is synthesised to a clean six-IMU take (`python -m gaip_blender synth`'s
writer), baked offline with the shipped models onto a new SMPL armature (blender.baking.bake_files,
translation on), and its root bone head read back frame by frame. Both trails start at the origin.
"""
import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MOCAP = Path("/work/shared/data/mocap")
# (file under MOCAP, title): a CMU walk the translation model never trained on (the pose model did),
# and an HDM05 jog round a circle from another lab, which neither model saw
CLIPS = (("cmu-expmap/test/walking_extra/walking_18.txt", "CMU walk (held out)"),
         ("hdm05/5/HDM_bk_jogLeftCircle4StepsRstart_004_120.amc", "HDM05 jog (other lab)"))
SIZE = (560, 320)
QUICK_SIZE = (112, 64)


def root_head(bpy, obj, frame):
    """World position of the root bone's head as Blender evaluates the armature at `frame`."""
    bpy.context.scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mw = np.array(ev.matrix_world)
    return mw[:3, :3] @ np.array(ev.pose.bones[0].head) + mw[:3, 3]


def baked_trails(bpy, ext, source, workdir):
    """(baked root xy (T,2), true root xy (T,2), seconds) in Blender's floor plane, metres."""
    from gaip_mocap.devtools.commands.synth import write_take
    from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS
    from gaip_mocap.gaip_blender.takefile import read_take
    from gaip_mocap.mocap_data.imu_realism import Realism
    from gaip_mocap.mocap_data.motion import load_smpl_motion
    motion = load_smpl_motion(source, fps=60.0)
    take_path = Path(workdir) / (Path(source).stem + ".gtake")
    write_take(motion, take_path, 0, Realism.parse("none"), overwrite=True, source_file=source)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    results, obj = baking.bake_files(bpy.context.scene, [take_path], baking.get_engine(None), "offline", baking.NEW)
    res = results[0]
    if not res.ok or res.translation != "on":
        raise SystemExit(f"{source}: {res.error or res.translation_note}")
    baked = np.array([root_head(bpy, obj, f) for f in range(1, res.frames + 1)])
    take = read_take(take_path)
    blender = ext.gaip_blender.blender_space.smpl_to_blender
    true = blender(REST_OFFSETS[0] + np.asarray(take.gt_trans, np.float64))
    return baked[:, :2] - baked[0, :2], true[:, :2] - true[0, :2], res.frames / res.fps


def render(bpy, ext, out, size=SIZE):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    dpi = 80
    fig, axes = plt.subplots(1, len(CLIPS), figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    with tempfile.TemporaryDirectory(prefix="gaip-trail-") as tmp:
        for ax, (rel, title) in zip(np.atleast_1d(axes), CLIPS):
            baked, true, seconds = baked_trails(bpy, ext, MOCAP / rel, tmp)
            ax.plot(true[:, 0], true[:, 1], color="0.55", lw=2.2, label="ground truth")
            ax.plot(baked[:, 0], baked[:, 1], color="#2a6fdb", lw=1.6, label="baked (estimated)")
            step = 60  # one dot a second
            ax.plot(true[::step, 0], true[::step, 1], "o", color="0.55", ms=3)
            ax.plot(baked[::step, 0], baked[::step, 1], "o", color="#2a6fdb", ms=3)
            ax.plot([0], [0], "k^", ms=5)
            end = np.linalg.norm(baked[-1] - true[-1])
            ax.set_title(f"{title}, {seconds:.1f} s: end {100 * end:.0f} cm apart", fontsize=8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=7)
            ax.set_xlabel("x (m)", fontsize=7)
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[0].set_ylabel("y (m)", fontsize=7)
        np.atleast_1d(axes)[0].legend(fontsize=7, loc="best")
    fig.tight_layout(pad=0.4)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return Path(out)


def main(argv=None):
    import os
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "walk-trail.png")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="gaip-guide-blender-user-"))
    import bpy
    import gaip_mocap
    from gaip_mocap.blender import baking  # noqa: F401  (the Blender layer)
    path = render(bpy, gaip_mocap, args.out, QUICK_SIZE if args.quick else SIZE)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
