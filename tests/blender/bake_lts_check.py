"""Run by test_blender_lts.py under an LTS bpy venv (not a pytest module):

    .venv42/bin/python tests/blender/bake_lts_check.py MODEL.onnx TAKE.gtake

Bakes the take with the extension's own bake path onto a new SMPL armature, then compares Blender's
evaluated pose-bone heads with numpy FK of the engine's solve. Prints one line
BAKE_LTS {"bpy": ..., "frames": ..., "action": ..., "max_head_error_m": ...}.
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from conftest import load_extension_package  # noqa: E402
from gaip_mocap.gaip_blender.blender_space import smpl_to_blender  # noqa: E402
from gaip_mocap.gaip_blender.fk import forward_kinematics  # noqa: E402


def main(model, take):
    ext = load_extension_package()
    ext.register()
    baking = sys.modules[ext.__name__ + ".blender.baking"]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    engine = baking.get_engine(model)
    res = baking.bake_file(scene, take, engine, "offline", lambda: baking.new_armature(scene))
    if res.error:
        print("BAKE_LTS " + json.dumps({"error": res.error}))
        return 1
    obj = bpy.data.objects[res.armature]
    solved = baking.solve_take(take, engine, "offline")
    _, pos = forward_kinematics(solved.pose.astype(np.float64))
    amap = ext.blender.armature.ArmatureMap(obj)
    worst = 0.0
    for t in range(0, res.frames, max(1, res.frames // 10)):
        scene.frame_set(baking.FRAME_START + t)
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        heads = np.array([np.array(ev.pose.bones[n].head) for n in amap.names])
        worst = max(worst, float(np.abs(heads - smpl_to_blender(pos[t])).max()))
    print("BAKE_LTS " + json.dumps({"bpy": bpy.app.version_string, "frames": res.frames, "action": res.action,
                                  "max_head_error_m": worst}))
    ext.unregister()
    return 0


if __name__ == "__main__":
    import os
    code = main(sys.argv[1], sys.argv[2])
    sys.stdout.flush()
    os._exit(code)  # bpy 4.2 may crash in its interpreter-exit teardown (see test_blender_lts.py)
