"""`make demo`: write out/demo.blend holding a posed, animated SMPL armature.

    python scripts/demo.py [--dist dist] [--out out/demo.blend]

Uses the extension the way an animator gets it: the zip built for this platform (from --dist) is
installed into a throw-away Blender user dir and enabled; without a zip it falls back to the
source tree. Steps are separate functions so a later demo can swap the motion source (e.g. bake a
bundled take) and keep the rest.
"""
import argparse
import importlib.util
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gaip_blender.rotations import axis_angle_to_matrix  # noqa: E402
from gaip_blender.skeleton import JOINT_NAMES  # noqa: E402

FPS = 60


def this_platform():
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(platform.machine().lower(),
                                                                        platform.machine().lower())
    system = {"darwin": "macos"}.get(platform.system().lower(), platform.system().lower())
    return f"{system}_{machine}"


def load_extension(bpy, dist):
    """Install + enable the built zip for this platform if there is one, else import the source."""
    zips = sorted(Path(dist).glob(f"gaip_mocap-*-{this_platform()}.zip")) if dist else []
    if zips:
        res = bpy.ops.extensions.package_install_files(filepath=str(zips[-1]), repo="user_default",
                                                       enable_on_install=True)
        if res != {'FINISHED'}:
            raise SystemExit(f"demo: installing {zips[-1]} failed: {res}")
        print(f"[demo] installed and enabled {zips[-1].name}")
        return sys.modules["bl_ext.user_default.gaip_mocap"]
    spec = importlib.util.spec_from_file_location("gaip_mocap", ROOT / "__init__.py",
                                                  submodule_search_locations=[str(ROOT)])
    ext = importlib.util.module_from_spec(spec)
    sys.modules["gaip_mocap"] = ext
    spec.loader.exec_module(ext)
    ext.register()
    print("[demo] no built zip for this platform: using the source tree")
    return ext


def walk_motion(seconds=2.0, fps=FPS):
    """A procedural walk cycle (SMPL local rotations (T,24,3,3) + translation (T,3)): arms down
    from the T-pose and swinging, legs stepping, the body moving forward (+z in SMPL)."""
    t = np.arange(int(seconds * fps)) / fps
    phase = 2 * np.pi * 0.9 * t  # ~0.9 strides a second
    aa = np.zeros((len(t), 24, 3))
    j = {n: i for i, n in enumerate(JOINT_NAMES)}
    swing = 0.45 * np.sin(phase)
    aa[:, j["left_hip"], 0], aa[:, j["right_hip"], 0] = -swing, swing
    aa[:, j["left_knee"], 0] = 0.6 * np.clip(np.sin(phase + 1.6), 0, None) + 0.05
    aa[:, j["right_knee"], 0] = 0.6 * np.clip(np.sin(phase + 1.6 + np.pi), 0, None) + 0.05
    aa[:, j["left_shoulder"]] = np.stack([0.4 * swing, np.zeros_like(t), -np.full_like(t, 1.2)], -1)
    aa[:, j["right_shoulder"]] = np.stack([-0.4 * swing, np.zeros_like(t), np.full_like(t, 1.2)], -1)
    aa[:, j["left_elbow"], 1], aa[:, j["right_elbow"], 1] = 0.3, -0.3
    aa[:, j["spine1"], 1] = 0.08 * np.sin(phase)
    aa[:, j["head"], 0] = 0.1
    trans = np.stack([np.zeros_like(t), 0.02 * np.cos(2 * phase), 1.2 * t], -1)
    return axis_angle_to_matrix(aa), trans


def build_scene(bpy, ext, motion):
    scene = bpy.context.scene
    scene.render.fps = FPS
    bpy.ops.gaip.add_smpl_armature(scheme='smpl', name="SMPL")
    obj = bpy.context.view_layer.objects.active
    local, trans = motion
    ext.operators.armature.write_smpl_action(obj, "demo_walk", local, trans, frame_start=1)
    scene.frame_start, scene.frame_end = 1, len(local)
    scene.frame_set(len(local) // 3)  # saved mid-stride, so the file opens on a posed armature
    return obj


def check_posed(bpy, obj):
    """Sanity: the saved armature is upright (head above feet) and not at its rest pose."""
    bpy.context.view_layer.update()
    pb = obj.pose.bones
    head_z, foot_z = pb["Head"].head.z, min(pb["L_Foot"].head.z, pb["R_Foot"].head.z)
    hand_drop = pb["L_Shoulder"].head.z - pb["L_Wrist"].head.z
    if not (head_z - foot_z > 1.0 and hand_drop > 0.3):
        raise SystemExit(f"demo: armature does not look posed (head-foot {head_z - foot_z:.2f} m, "
                         f"wrist below shoulder {hand_drop:.2f} m)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dist", default=str(ROOT / "dist"), help="folder with the built zips")
    ap.add_argument("--out", default=str(ROOT / "out" / "demo.blend"))
    args = ap.parse_args(argv)
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-demo-blender-user-")
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    ext = load_extension(bpy, args.dist)
    obj = build_scene(bpy, ext, walk_motion())
    check_posed(bpy, obj)
    out = Path(args.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out), compress=True)
    print(f"[demo] wrote {out} (action {obj.animation_data.action.name!r}, "
          f"{bpy.context.scene.frame_end} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
