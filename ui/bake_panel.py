"""Baking in the UI: the "Bake IMU Takes" section of the GAIP sidebar tab and the
File > Import > "IMU take (GAIP)" menu entry."""
import json
from pathlib import Path

import bpy

from ..gaip_blender.model_card import DEFAULT_MODEL
from ..operators.bake import menu_func_import

_card_cache = {}


def shipped_model_label():
    """One line about the shipped model, from its card (cheap: no hashing; the bake verifies)."""
    card = DEFAULT_MODEL.with_suffix(".json")
    try:
        key = (card.stat().st_mtime_ns, DEFAULT_MODEL.stat().st_size)
    except OSError:
        return "No shipped model (models/gaip.onnx)", 'ERROR'
    if key not in _card_cache:
        try:
            data = json.loads(Path(card).read_text(encoding="utf-8"))
            _card_cache.clear()
            moves = "moves through the scene" if data.get("translation") else "in place (no translation model)"
            _card_cache[key] = f"Model {data.get('name', 'gaip')} {data.get('version', '?')}, {moves}"
        except (OSError, ValueError):
            return "Model card unreadable", 'ERROR'
    return _card_cache[key], 'CHECKMARK'


class GAIP_PT_bake(bpy.types.Panel):
    bl_idname = "GAIP_PT_bake"
    bl_label = "Bake IMU takes"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "GAIP"
    bl_parent_id = "GAIP_PT_main"

    def draw(self, context):
        layout = self.layout
        text, icon = shipped_model_label()
        layout.label(text=text, icon=icon)
        col = layout.column(align=True)
        op = col.operator("gaip.import_imu_take", text="Bake take(s), offline", icon='IMPORT')
        op.mode = 'OFFLINE'
        op = col.operator("gaip.import_imu_take", text="Bake take(s), online", icon='IMPORT')
        op.mode = 'ONLINE'
        layout.operator("gaip.batch_bake_folder", text="Batch bake folder…", icon='FILE_FOLDER')
        obj = context.active_object
        anim = obj.animation_data if obj is not None and obj.type == 'ARMATURE' else None
        if anim is not None and anim.action is not None and "gaip_mode" in anim.action:
            act = anim.action
            layout.label(text=f"{act.name}: {act['gaip_mode']}, {int(act.frame_range[1] - act.frame_range[0]) + 1}"
                              f" frames, root {act.get('gaip_translation', 'off')}", icon='ACTION')


CLASSES = (GAIP_PT_bake,)
MENUS = (("TOPBAR_MT_file_import", menu_func_import),)
