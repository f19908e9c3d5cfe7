"""Render the illustrations of docs/guide.md from the project's own code (bpy headless, Workbench).

    python scripts/render_guide_images.py [--out docs/images] [--quick] [--only NAME ...]

Every picture is built by the functions the extension uses (build_smpl_armature, build_mannequin,
imu_synth sensor sites, the example take, retarget_onto), so re-running it after a code change keeps
the guide true. --quick renders tiny images (for the test); the default size keeps each PNG small.
"""
import argparse
import importlib
import importlib.util
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TAKE = ROOT / "examples" / "cmu94_indian_dance.gtake"

# name -> what it shows (the guide references each as images/<name>.png; tests check both ways)
IMAGES = {
    "armature-mannequin": "the SMPL armature (as bones) and its mannequin, T-pose",
    "sensor-placement": "where the six IMUs go, on the mannequin",
    "example-take": "poses of the example take on the mannequin",
    "retarget-mixamo": "a take on SMPL, a Mixamo-style rig at rest (arms down) and retargeted",
    "walk-trail": "baked walks from above: the root's trail beside the ground truth (matplotlib)",
}
SIZE = (560, 320)
QUICK_SIZE = (112, 64)
SENSOR_COLOURS = ((0.90, 0.20, 0.15), (0.15, 0.45, 0.90), (0.95, 0.60, 0.10), (0.20, 0.65, 0.30),
                  (0.65, 0.25, 0.80), (0.10, 0.70, 0.75))
# SMPL armatures stand with the pelvis at REST_OFFSETS[0]: feet near z = -1.2, head top near 0.5
CENTER_Z, LABEL_Z = -0.3, 0.72
BODY = (0.78, 0.78, 0.80)
BONES = (0.35, 0.35, 0.40)
RIG = (0.85, 0.55, 0.35)


def load_extension():
    """The source tree's extension package, as the development install names it (gaip_mocap), with the
    modules the images use imported."""
    import gaip_mocap
    for sub in ("blender.armature", "blender.mannequin_mesh", "blender.retarget_apply", "mocap_data.imu_synth",
                "gaip_blender.importers", "gaip_blender.mannequin", "gaip_blender.blender_space"):
        importlib.import_module(f"gaip_mocap.{sub}")
    return gaip_mocap


class Renderer:
    def __init__(self, bpy, ext, size):
        self.bpy, self.ext, self.size = bpy, ext, size

    def reset(self):
        bpy = self.bpy
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        scene = bpy.context.scene
        scene.render.engine = 'BLENDER_WORKBENCH'
        scene.display.shading.light = 'STUDIO'
        scene.display.shading.color_type = 'OBJECT'
        scene.render.resolution_x, scene.render.resolution_y = self.size
        scene.render.resolution_percentage = 100
        scene.render.image_settings.file_format = 'PNG'
        scene.render.image_settings.color_mode = 'RGB'
        scene.render.image_settings.compression = 100
        world = bpy.data.worlds.new("guide_world")
        world.color = (0.95, 0.95, 0.95)
        scene.world = world
        return scene

    def camera(self, scene, center, width, height=2.4, azimuth_deg=0.0, elevation_deg=6.0):
        """Orthographic camera looking at center (Blender coords) from the front (-y), showing at least
        width x height metres."""
        bpy = self.bpy
        data = bpy.data.cameras.new("guide_camera")
        data.type = 'ORTHO'
        data.ortho_scale = max(width, height * self.size[0] / self.size[1])
        cam = bpy.data.objects.new("guide_camera", data)
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        d = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
        cam.location = tuple(np.asarray(center) + 10.0 * d)
        cam.rotation_euler = (math.pi / 2 - el, 0.0, az)
        scene.collection.objects.link(cam)
        scene.camera = cam

    def label(self, scene, text, location, size=0.11, color=(0.15, 0.15, 0.15)):
        curve = self.bpy.data.curves.new(f"label_{text}", 'FONT')
        curve.body = text
        curve.align_x = 'CENTER'
        curve.size = size
        obj = self.bpy.data.objects.new(f"label_{text}", curve)
        obj.location = location
        obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
        obj.color = (*color, 1.0)
        scene.collection.objects.link(obj)
        return obj

    def smpl_figure(self, scene, name, x=0.0, color=BODY):
        arm = self.ext.blender.armature.build_smpl_armature(scene.collection, name, "smpl", location=(x, 0, 0))
        body = self.ext.blender.mannequin_mesh.build_mannequin(arm)
        body.color = (*color, 1.0)
        return arm, body

    def bone_sticks(self, scene, arm, radius, color):
        """A thin skinned capsule along every bone of arm (any rig): how its bones look, for Workbench."""
        capsule = self.ext.gaip_blender.mannequin.capsule
        verts, faces, groups = [], [], []
        for bone in arm.data.bones:
            p0, p1 = np.array(bone.head_local), np.array(bone.tail_local)
            if np.linalg.norm(p1 - p0) < 1e-6:
                continue
            v, f = capsule(p0, p1, radius * bone.length ** 0.5, sides=6, rings=2)
            base = sum(len(x) for x in verts)
            verts.append(v)
            faces += [tuple(i + base for i in face) for face in f]
            groups.append((bone.name, range(base, base + len(v))))
        mesh = self.bpy.data.meshes.new(f"{arm.name}_sticks")
        mesh.from_pydata(np.concatenate(verts).tolist(), [], faces)
        obj = self.bpy.data.objects.new(mesh.name, mesh)
        scene.collection.objects.link(obj)
        obj.parent = arm
        for bone, idx in groups:
            obj.vertex_groups.new(name=bone).add(list(idx), 1.0, 'REPLACE')
        obj.modifiers.new("Armature", 'ARMATURE').object = arm
        obj.color = (*color, 1.0)
        return obj

    def marker(self, scene, name, location, radius, color):
        import bmesh
        mesh = self.bpy.data.meshes.new(name)
        bm = bmesh.new()
        bmesh.ops.create_icosphere(bm, subdivisions=2, radius=radius)
        bm.to_mesh(mesh)
        bm.free()
        obj = self.bpy.data.objects.new(name, mesh)
        obj.location = tuple(location)
        obj.color = (*color, 1.0)
        scene.collection.objects.link(obj)
        return obj

    def render(self, scene, path):
        scene.render.filepath = str(path)
        self.bpy.ops.render.render(write_still=True)
        return path


def example_motion(ext):
    """(local (T,24,3,3), note): the example take baked offline with the shipped model, or the take's
    own reference motion while no model is shipped."""
    rec = ext.gaip_blender.importers.load_imu_file(TAKE)
    model = ROOT / "models" / "gaip.onnx"
    if model.is_file() and model.with_suffix(".json").is_file():
        from gaip_mocap.gaip_blender.engine import Engine
        from gaip_mocap.gaip_blender.take_solve import solve_take
        return solve_take(TAKE, Engine(model)).pose, "baked offline with the shipped model"
    if rec.gt_pose is None:
        raise SystemExit(f"{TAKE} has no reference motion and no model is shipped")
    return rec.gt_pose, "the take's reference motion (no shipped model yet)"


def img_armature_mannequin(r, out):
    scene = r.reset()
    arm, _ = r.smpl_figure(scene, "Bones", x=-0.95)
    arm.children[0].hide_render = True  # show the bones of the left figure only
    r.bone_sticks(scene, arm, 0.035, BONES)
    r.smpl_figure(scene, "Mannequin", x=0.95)
    r.label(scene, "SMPL armature", (-0.95, 0, LABEL_Z))
    r.label(scene, "with mannequin", (0.95, 0, LABEL_Z))
    r.camera(scene, (0, 0, CENTER_Z), 3.7)
    return r.render(scene, out)


def img_sensor_placement(r, out):
    ext = r.ext
    scene = r.reset()
    arm, _ = r.smpl_figure(scene, "Body")
    synth, space = ext.mocap_data.imu_synth, ext.gaip_blender.blender_space
    skel = ext.gaip_blender.skeleton
    eye = np.broadcast_to(np.eye(3), (1, 24, 3, 3))
    rest = skel.rest_joints()[None]
    sites = space.smpl_to_blender(synth.sensor_sites(eye, rest)[0])  # (6,3), armature at the origin
    radius = {j: rad for j, _, _, rad in ext.gaip_blender.mannequin.segments(*space.rest_bone_layout())}
    for i, (name, joint) in enumerate(zip(skel.IMU_NAMES, skel.IMU_JOINTS)):
        front = sites[i] + np.array([0.0, -radius.get(joint, 0.05), 0.0])  # on the skin, facing the camera
        r.marker(scene, f"imu_{name}", front, 0.035, SENSOR_COLOURS[i])
        side = 1.0 if front[0] > 0.02 else -1.0 if front[0] < -0.02 else 1.0  # centre ones: to the right
        x_text = front[0] + side * 0.45
        colour = tuple(0.7 * c for c in SENSOR_COLOURS[i])
        r.label(scene, name.replace("_", " "), (x_text, -0.3, front[2] + 0.06), size=0.08, color=colour)
    r.camera(scene, (0, 0, CENTER_Z), 2.9)
    return r.render(scene, out)


def _facing_yaw(local):
    fwd = np.asarray(local)[:, 0] @ np.array([0.0, 0.0, 1.0])  # SMPL +z forward
    x, y = fwd[:, 0].mean(), -fwd[:, 2].mean()
    return float(-math.pi / 2 - math.atan2(y, x) + math.radians(20.0))


def img_example_take(r, out, count=5):
    ext = r.ext
    scene = r.reset()
    local, note = example_motion(ext)
    yaw = _facing_yaw(local)
    frames = np.linspace(0, len(local) - 1, count + 2).round().astype(int)[1:-1]
    spacing = 1.2
    for k, f in enumerate(frames):
        x = (k - (count - 1) / 2) * spacing
        arm, _ = r.smpl_figure(scene, f"Pose{k}", x=x)
        arm.rotation_euler = (0.0, 0.0, yaw)
        ext.blender.armature.apply_smpl_pose(arm, local[f])
        r.label(scene, f"{f / 60:.1f} s", (x, 0, LABEL_Z), size=0.12)
    r.camera(scene, (0, 0, CENTER_Z), count * spacing + 0.6)
    print(f"[guide] example-take: {note}, frames {list(frames)}")
    return r.render(scene, out)


def mixamo_rig(bpy, scene, name, x, arm_down_deg=40.0):
    """A Mixamo-named rig ("mixamorig:Hips", ...) on SMPL-like joints with the arms lowered (A-pose),
    rolls as an FBX import leaves them (random here), bone lengths in centimetres, object scale 0.01."""
    from gaip_mocap.gaip_blender.retarget_rig import MIXAMO
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    from gaip_mocap.gaip_blender.blender_space import smpl_to_blender
    from gaip_mocap.gaip_blender.skeleton import PARENTS, rest_joints
    j = rest_joints()[:22].copy()
    for sh, sign in ((16, 1.0), (17, -1.0)):
        down = axis_angle_to_matrix(np.array([0.0, 0.0, -sign * math.radians(arm_down_deg)]))
        for k in (sh + 2, sh + 4):
            j[k] = j[sh] + down @ (j[k] - j[sh])
    heads = 100.0 * smpl_to_blender(j)  # same height as an SMPL armature
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    obj.scale = (0.01,) * 3
    obj.location = (x, 0, 0)
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    rng = np.random.default_rng(3)
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode='EDIT')
        ebs = []
        for k, bone in enumerate(MIXAMO):
            eb = data.edit_bones.new("mixamorig:" + bone)
            child = {0: 3, 9: 12}.get(k, next((c for c in range(22) if PARENTS[c] == k), None))
            d = heads[child] - heads[k] if child is not None else heads[k] - heads[PARENTS[k]]
            if child is None:
                d = d / np.linalg.norm(d) * 8.0
            eb.head, eb.tail, eb.roll = heads[k], heads[k] + d, rng.uniform(-math.pi, math.pi)
            ebs.append(eb)
        for k, p in enumerate(PARENTS[:22]):
            if p >= 0:
                ebs[k].parent = ebs[p]
        bpy.ops.object.mode_set(mode='OBJECT')
    return obj


def img_retarget_mixamo(r, out):
    ext, bpy = r.ext, r.bpy
    scene = r.reset()
    local, _ = example_motion(ext)
    f = int(len(local) * 0.33)
    yaw = _facing_yaw(local)
    src, _ = r.smpl_figure(scene, "SMPL", x=-1.3)
    src.rotation_euler = (0.0, 0.0, yaw)
    ext.blender.armature.apply_smpl_pose(src, local[f])
    rest = mixamo_rig(bpy, scene, "RigRest", 0.0)
    r.bone_sticks(scene, rest, 0.5, RIG)  # radius in the rig's centimetre units
    rig = mixamo_rig(bpy, scene, "Rig", 1.3)
    rig.rotation_euler = (0.0, 0.0, yaw)
    r.bone_sticks(scene, rig, 0.5, RIG)
    action, _ = ext.blender.retarget_apply.retarget_onto(rig, local[f:f + 1], None)
    scene.frame_set(1)
    r.label(scene, "take on SMPL", (-1.3, 0, LABEL_Z))
    r.label(scene, "Mixamo rig at rest", (0.0, 0, LABEL_Z))
    r.label(scene, "retargeted", (1.3, 0, LABEL_Z))
    r.camera(scene, (0, 0, CENTER_Z), 4.0)
    return r.render(scene, out)


def img_walk_trail(r, out):
    """scripts/render_translation_trail.py (matplotlib, the same size as the renders)."""
    importlib.import_module("gaip_mocap.blender.baking")
    spec = importlib.util.spec_from_file_location("render_translation_trail",
                                                  ROOT / "scripts" / "render_translation_trail.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.render(r.bpy, r.ext, out, r.size)


RENDER = {"armature-mannequin": img_armature_mannequin, "sensor-placement": img_sensor_placement,
          "example-take": img_example_take, "retarget-mixamo": img_retarget_mixamo,
          "walk-trail": img_walk_trail}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    ap.add_argument("--quick", action="store_true", help=f"tiny images ({QUICK_SIZE[0]}x{QUICK_SIZE[1]})")
    ap.add_argument("--only", nargs="+", choices=sorted(IMAGES), default=None)
    args = ap.parse_args(argv)
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="gaip-guide-blender-user-"))
    import bpy
    ext = load_extension()
    r = Renderer(bpy, ext, QUICK_SIZE if args.quick else SIZE)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only or IMAGES:
        t0 = time.perf_counter()
        path = RENDER[name](r, args.out / f"{name}.png")
        print(f"[guide] wrote {path} ({path.stat().st_size // 1024} KB, {time.perf_counter() - t0:.1f} s): "
              f"{IMAGES[name]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
