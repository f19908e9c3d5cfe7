"""`make demo`: bake the example take with the shipped model, offline and online, into out/demo.blend
and render out/demo.png, a contact sheet of 8 frames.

    python scripts/demo.py [--dist dist] [--out out/demo.blend] [--take examples/cmu94_indian_dance.gtake]
                           [--model MODEL.onnx]

Uses the extension the way an animator gets it: the zip built for this platform (from --dist) is
installed into a throw-away Blender user dir and enabled; without a zip it falls back to the source
tree. The model is the one shipped in the installed extension (models/gaip.onnx), else the source
tree's; while no model has been shipped yet the demo says so loudly and bakes with a tiny random-weight
model exported on the spot (the motion is then meaningless, only the pipeline is shown).

The scene holds three SMPL armatures side by side, each with a simple skinned stick mesh so Workbench
can render it: the take's ground truth (left), the offline bake (middle), the online bake (right).
"""
import argparse
import importlib
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from gaip_mocap.gaip_blender.blender_space import rest_bone_layout
from gaip_mocap.gaip_blender.skeleton import PARENTS

DEFAULT_TAKE = ROOT / "examples" / "cmu94_indian_dance.gtake"
SPACING = 1.5  # metres between the three figures (T-pose arms must not overlap)
FIGURES = (("Truth", "ground truth", (0.55, 0.55, 0.55)), ("Offline", "offline", (0.15, 0.45, 0.85)),
           ("Online", "online", (0.90, 0.45, 0.10)))
TILE = (480, 240)  # pixels per frame of the contact sheet
SHEET_COLUMNS, SHEET_FRAMES = 4, 8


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
        ext = sys.modules["bl_ext.user_default.gaip_mocap"]
    else:
        import gaip_mocap as ext  # the source tree, as the development install names it
        ext.register()
        print("[demo] no built zip for this platform: using the source tree")
    for sub in ("blender.baking", "blender.armature", "gaip_blender.importers", "gaip_blender.take_solve"):
        importlib.import_module(f"{ext.__name__}.{sub}")
    return ext


def pick_model(ext, override):
    """(model path, note). Shipped model of the installed extension, else the source tree's, else a
    tiny random-weight stand-in (said loudly)."""
    if override:
        return Path(override), f"model {override} (--model)"
    for base in (Path(ext.__file__).parent, ROOT):
        path = base / "models" / "gaip.onnx"
        if path.is_file() and path.with_suffix(".json").is_file():
            return path, f"shipped model {path}"
    from gaip_mocap.devtools.tiny_model import export_tiny_model
    onnx_path, _ = export_tiny_model(Path(tempfile.mkdtemp(prefix="gaip-demo-model-")), hidden=32)
    banner = "!" * 78
    print(f"[demo] {banner}\n[demo] NO SHIPPED MODEL YET (models/gaip.onnx is missing): baking with a tiny "
          f"RANDOM-WEIGHT\n[demo] model exported for the demo. The baked motion is meaningless; only the "
          f"pipeline runs.\n[demo] {banner}")
    return onnx_path, "NO SHIPPED MODEL YET: tiny random-weight stand-in"


def stick_mesh(bpy, arm_obj, names, radius=0.035):
    """A skinned stick figure for arm_obj: one rigid segment per parent -> child joint, weighted to the
    parent bone (whose transform places the child joint), and a head blob. Workbench renders meshes,
    not bones."""
    heads, tails = rest_bone_layout()
    verts, faces, groups = [], [], []

    def segment(a, b, r, bone, at=0.2):
        d = b - a
        length = np.linalg.norm(d)
        if length < 1e-6:
            return
        u = d / length
        side = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        other = np.cross(u, side)
        base = len(verts)
        mid = a + at * d
        ring = [mid + r * (np.cos(k * np.pi / 2) * side + np.sin(k * np.pi / 2) * other) for k in range(4)]
        verts.extend([a, *ring, b])
        for k in range(4):
            r0, r1 = base + 1 + k, base + 1 + (k + 1) % 4
            faces.append((base, r1, r0))
            faces.append((r0, r1, base + 5))
        groups.append((bone, range(base, base + 6)))

    for j, p in enumerate(PARENTS):
        if p >= 0:
            segment(heads[p], heads[j], radius, names[p])
    head = 15
    up = tails[head] - heads[head]
    segment(heads[head], heads[head] + 2.8 * up, 0.085, names[head], at=0.5)
    for leaf in (10, 11, 22, 23):  # feet and hands
        segment(heads[leaf], tails[leaf], radius * 0.8, names[leaf])
    mesh = bpy.data.meshes.new(f"{arm_obj.name}_body")
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    mesh.update()
    body = bpy.data.objects.new(f"{arm_obj.name}_body", mesh)
    arm_obj.users_collection[0].objects.link(body)
    body.parent = arm_obj
    for bone, idx in groups:
        vg = body.vertex_groups.get(bone) or body.vertex_groups.new(name=bone)
        vg.add(list(idx), 1.0, 'REPLACE')
    mod = body.modifiers.new("Armature", 'ARMATURE')
    mod.object = arm_obj
    return body


def label(bpy, scene, text, location, color):
    curve = bpy.data.curves.new(f"label_{text}", 'FONT')
    curve.body = text
    curve.align_x = 'CENTER'
    curve.size = 0.16
    obj = bpy.data.objects.new(f"label_{text}", curve)
    obj.location = location
    obj.rotation_euler = (np.pi / 2, 0.0, 0.0)
    obj.color = (*color, 1.0)
    scene.collection.objects.link(obj)
    return obj


def facing_yaw(gt_pose, view=np.radians(25.0)):
    """Turn about Blender z so the dancer's mean facing points at the camera (-y), plus a 3/4 view.
    Every figure gets the same turn (their headings come from the same pelvis sensor)."""
    if gt_pose is None:
        return 0.0
    fwd = np.asarray(gt_pose)[:, 0] @ np.array([0.0, 0.0, 1.0])  # SMPL +z forward, (T,3)
    x, y = fwd[:, 0].mean(), -fwd[:, 2].mean()  # in Blender: (x, -z)
    return float(np.arctan2(-1.0, 0.0) - np.arctan2(y, x) + view)


def build_scene(bpy, ext, take_path, model_path):
    """Three armatures: ground truth, offline bake, online bake. Returns (figures, baked results)."""
    baking = ext.blender.baking
    armature = ext.blender.armature
    scene = bpy.context.scene
    engine = baking.get_engine(model_path)
    rec = ext.gaip_blender.importers.load_imu_file(take_path)
    figures, results = {}, {}
    yaw = facing_yaw(rec.gt_pose if rec.gt_pose is not None else None)
    for k, (name, mode, color) in enumerate(FIGURES):
        obj = armature.build_smpl_armature(scene.collection, name, "smpl", location=((k - 1) * SPACING, 0, 0))
        obj.rotation_euler = (0.0, 0.0, yaw)
        obj.color = (*color, 1.0)
        body = stick_mesh(bpy, obj, ext.blender.armature.ArmatureMap(obj).names)
        body.color = (*color, 1.0)
        label(bpy, scene, mode, ((k - 1) * SPACING, 0.0, 0.78), color)
        figures[mode] = obj
        if mode == "ground truth":
            if rec.gt_pose is None:
                raise SystemExit(f"demo: {take_path} carries no ground truth")
            armature.write_smpl_action(obj, f"{Path(take_path).stem}_truth", rec.gt_pose)
            continue
        t0 = time.perf_counter()
        res, _ = baking.bake_files(scene, [take_path], engine, mode, obj, name_suffix=f"_{mode}")
        if not res[0].ok:
            raise SystemExit(f"demo: baking {mode} failed: {res[0].error}")
        results[mode] = res[0]
        print(f"[demo] baked {mode}: Action {res[0].action!r}, {res[0].frames} frames in "
              f"{time.perf_counter() - t0:.2f} s")
    return figures, results, rec


def report_accuracy(ext, bpy, results, rec):
    """Joint-angle error of each bake against the take's ground truth (the take's own motion)."""
    from gaip_mocap.mocap_data import metrics  # a developer tool, not in the zip
    engine = ext.blender.baking.get_engine(bpy.context.scene["gaip_demo_model_path"])  # cached
    scores = {}
    for mode, res in results.items():
        sol = ext.gaip_blender.take_solve.solve_take(res.path, engine, mode)
        n = min(len(sol.pose), len(rec.gt_pose))
        m = metrics.sequence_metrics(sol.pose[:n], rec.gt_pose[:n], fps=sol.fps)
        scores[mode] = m
        print(f"[demo] {mode:>7} vs ground truth: SIP {m['sip_deg']:.1f} deg, angular {m['ang_deg']:.1f} deg, "
              f"position {m['pos_cm']:.1f} cm")
    return scores


def setup_render(bpy, scene):
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.color_type = 'OBJECT'
    scene.render.resolution_x, scene.render.resolution_y = TILE
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'PNG'
    scene.render.film_transparent = False
    world = bpy.data.worlds.new("demo_world")
    world.color = (0.93, 0.93, 0.93)
    scene.world = world
    cam_data = bpy.data.cameras.new("demo_camera")
    cam_data.type = 'ORTHO'
    cam_data.ortho_scale = 3 * SPACING + 0.3
    cam = bpy.data.objects.new("demo_camera", cam_data)
    cam.location = (0.0, -8.0, -0.25)
    cam.rotation_euler = (np.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam


def render_contact_sheet(bpy, scene, out_png, frames):
    """Render each frame small with Workbench and tile them (numpy) into one PNG."""
    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, f in enumerate(frames):
            scene.frame_set(int(f))
            scene.render.filepath = str(Path(tmp) / f"f{k:02d}.png")
            bpy.ops.render.render(write_still=True)
            img = bpy.data.images.load(scene.render.filepath)
            px = np.empty(img.size[0] * img.size[1] * 4, np.float32)
            img.pixels.foreach_get(px)
            tiles.append(px.reshape(img.size[1], img.size[0], 4)[::-1])  # rows top-down
            bpy.data.images.remove(img)
    h, w = tiles[0].shape[:2]
    rows = int(np.ceil(len(tiles) / SHEET_COLUMNS))
    sheet = np.ones((rows * h, SHEET_COLUMNS * w, 4), np.float32)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, SHEET_COLUMNS)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
        sheet[r * h:(r + 1) * h, c * w] = (0.6, 0.6, 0.6, 1.0)  # thin separators
        sheet[r * h, c * w:(c + 1) * w] = (0.6, 0.6, 0.6, 1.0)
    img = bpy.data.images.new("demo_sheet", sheet.shape[1], sheet.shape[0], alpha=False)
    img.pixels.foreach_set(sheet[::-1].ravel())
    img.filepath_raw = str(out_png)
    img.file_format = 'PNG'
    img.save()
    bpy.data.images.remove(img)
    return sheet.shape[1], sheet.shape[0]


def check_posed(bpy, figures):
    """Sanity: every figure is upright (head above feet) and moves (not at rest all the time)."""
    scene = bpy.context.scene
    for mode, obj in figures.items():
        pb = obj.pose.bones
        spans, wrists = [], []
        for f in np.linspace(scene.frame_start, scene.frame_end, 6).astype(int):
            scene.frame_set(int(f))
            spans.append(pb["Head"].head.z - min(pb["L_Ankle"].head.z, pb["R_Ankle"].head.z))
            wrists.append(np.array(pb["L_Wrist"].head))
        motion = np.ptp(np.array(wrists), axis=0).max()
        print(f"[demo] {mode:>12}: head above ankles {min(spans):.2f}..{max(spans):.2f} m, "
              f"left wrist moves {motion:.2f} m")
        if mode == "ground truth" and not (min(spans) > 1.0 and motion > 0.05):
            raise SystemExit(f"demo: the {mode} armature does not look posed")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dist", default=str(ROOT / "dist"), help="folder with the built zips")
    ap.add_argument("--out", default=str(ROOT / "out" / "demo.blend"))
    ap.add_argument("--png", default=None, help="contact sheet (default: --out with .png)")
    ap.add_argument("--take", default=str(DEFAULT_TAKE))
    ap.add_argument("--model", default=None, help="model to bake with (default: the shipped one)")
    args = ap.parse_args(argv)
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-demo-blender-user-")
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    ext = load_extension(bpy, args.dist)
    model_path, model_note = pick_model(ext, args.model)
    print(f"[demo] baking {args.take} with {model_note}")
    scene = bpy.context.scene
    scene["gaip_demo_model"] = model_note
    scene["gaip_demo_model_path"] = str(model_path)
    try:
        figures, results, rec = build_scene(bpy, ext, args.take, model_path)
    except ext.gaip_blender.errors.GaipError as exc:  # e.g. a model that does not match its card
        raise SystemExit(f"demo: {exc}") from None
    check_posed(bpy, figures)
    report_accuracy(ext, bpy, results, rec)
    out = Path(args.out).resolve()
    png = Path(args.png).resolve() if args.png else out.with_suffix(".png")
    out.parent.mkdir(parents=True, exist_ok=True)
    setup_render(bpy, scene)
    frames = np.linspace(scene.frame_start, scene.frame_end, SHEET_FRAMES).round().astype(int)
    t0 = time.perf_counter()
    size = render_contact_sheet(bpy, scene, png, frames)
    print(f"[demo] wrote {png} ({size[0]}x{size[1]}, frames {list(frames)}; left to right: "
          f"{', '.join(m for _, m, _ in FIGURES)}) in {time.perf_counter() - t0:.1f} s")
    scene.frame_set(int(frames[3]))
    bpy.ops.wm.save_as_mainfile(filepath=str(out), compress=True)
    print(f"[demo] wrote {out} (Actions {sorted(a.name for a in bpy.data.actions)}, "
          f"{scene.frame_end} frames at {scene.render.fps} fps; {model_note})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
