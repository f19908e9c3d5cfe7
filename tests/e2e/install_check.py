"""Install a built extension zip into an isolated Blender user dir, enable, use, disable, re-enable.

    python install_check.py ZIP USER_DIR [TAKE MODEL]   (prints one JSON object; exit 0 even on check failures)

With TAKE and MODEL it also bakes TAKE with the installed File > Import operator and that model.

Runs in its own process because bpy may be imported only once per process and
BLENDER_USER_RESOURCES must be set before that import.
"""
import json
import os
import sys
import traceback
from pathlib import Path

zip_path, user_dir = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
take_path, model_path = (sys.argv[3], sys.argv[4]) if len(sys.argv) > 4 else (None, None)
os.environ["BLENDER_USER_RESOURCES"] = str(user_dir)

import bpy  # noqa: E402
import addon_utils  # noqa: E402  (on sys.path once bpy is imported)

MODULE = "bl_ext.user_default.gaip_mocap"
report = {"steps": []}


def step(name, ok, detail=""):
    report["steps"].append({"name": name, "ok": bool(ok), "detail": str(detail)})


def classes_present():
    return {n: hasattr(bpy.types, n) for n in ("GAIP_OT_add_smpl_armature", "GAIP_PT_main",
                                               "GAIP_OT_import_imu_take", "GAIP_PT_bake")}


def import_menu_entries():
    return [f for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
            if getattr(f, "__module__", "").startswith(MODULE)]


try:
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    res = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True)
    step("install", res == {'FINISHED'}, res)
    enabled = {m.module for m in bpy.context.preferences.addons}
    step("enabled", MODULE in enabled and MODULE in sys.modules, sorted(enabled))
    installed = Path(bpy.utils.user_resource('EXTENSIONS', path="user_default")) / "gaip_mocap"
    step("files in user dir", (installed / "blender_manifest.toml").exists()
         and str(installed).startswith(str(user_dir)), installed)
    site = list(user_dir.glob("**/site-packages"))
    step("wheels installed", any((s / "onnxruntime").is_dir() and (s / "serial").is_dir() for s in site), site)
    step("extension site-packages on sys.path", any(str(s) in sys.path for s in site), sys.path)
    step("classes after enable", all(classes_present().values()), classes_present())
    res = bpy.ops.gaip.add_smpl_armature(scheme='smplx')
    obj = bpy.context.view_layer.objects.active
    step("operator runs", res == {'FINISHED'} and obj is not None and obj.type == 'ARMATURE'
         and len(obj.data.bones) == 24 and "left_hip" in obj.data.bones, res)
    step("File > Import entry", len(import_menu_entries()) == 1, import_menu_entries())
    if take_path:
        res = bpy.ops.gaip.import_imu_take(filepath=take_path, mode='ONLINE', target='__NEW__',
                                           model_path=model_path)
        name = Path(take_path).stem
        step("bake operator runs", res == {'FINISHED'} and name in bpy.data.actions
             and bpy.context.view_layer.objects.active.animation_data.action.name == name, res)
    pkg = sys.modules[MODULE]
    step("core comes from the installed package", Path(pkg.gaip_blender.__file__).is_relative_to(installed),
         pkg.gaip_blender.__file__)
    for cycle in (1, 2):
        bpy.ops.preferences.addon_disable(module=MODULE)
        step(f"classes gone after disable {cycle}", not any(classes_present().values()), classes_present())
        step(f"operator gone after disable {cycle}", "add_smpl_armature" not in dir(bpy.ops.gaip), "")
        step(f"menu entry gone after disable {cycle}", not import_menu_entries(), import_menu_entries())
        bpy.ops.preferences.addon_enable(module=MODULE)
        step(f"classes back after enable {cycle + 1}", all(classes_present().values()), classes_present())
    bpy.ops.preferences.addon_disable(module=MODULE)
    step("disabled at the end", not addon_utils.check(MODULE)[1], addon_utils.check(MODULE))
except Exception:
    step("no exception", False, traceback.format_exc())

print("INSTALL_CHECK " + json.dumps(report))
