"""Export a take (an armature playing one Action) to BVH or FBX with Blender's own exporters.

    export_take(obj, action, "walk.fbx")      # or .bvh; returns the Path written

For the Takes panel and the batch command. The armature plays `action` over its keyed frame range
during the export; its previous Action/slot, the active object and the selection are restored after.
FBX: the armature (and its mannequin or other child meshes when include_children) with this one
Action baked, no leaf bones added, Blender's default axes (-Z forward, Y up in the file).
"""
from contextlib import contextmanager
from pathlib import Path

import bpy

from ..gaip_blender.errors import InputError

FORMATS = (".bvh", ".fbx")


@contextmanager
def playing(obj, action):
    """obj plays action (slot included on 4.4+) inside the block; frame range = the action's keys."""
    if obj is None or obj.type != 'ARMATURE':
        raise InputError("export needs an armature object", field="object")
    if action is None:
        raise InputError(f"{obj.name!r}: no action to export", field="action")
    anim = obj.animation_data or obj.animation_data_create()
    previous = (anim.action, getattr(anim, "action_slot", None))
    anim.action = action
    if hasattr(action, "slots") and len(action.slots) and anim.action_slot is None:
        anim.action_slot = action.slots[0]
    view_layer = bpy.context.view_layer
    active = view_layer.objects.active
    selected = [o for o in view_layer.objects if o.select_get()]
    try:
        start, end = (int(round(v)) for v in action.frame_range)
        yield start, end
    finally:
        for o in view_layer.objects:
            o.select_set(o in selected)
        view_layer.objects.active = active
        anim.action = previous[0]
        if previous[0] is not None and previous[1] is not None:
            anim.action_slot = previous[1]


def _check(res, filepath, what):
    if res != {'FINISHED'} or not filepath.is_file():
        raise InputError(f"Blender's {what} exporter failed ({res})", path=filepath)
    return filepath


def export_bvh(obj, action, filepath, scene=None):
    """BVH of obj playing action (root translation only, native rotation orders)."""
    filepath = Path(filepath)
    filepath.parent.mkdir(parents=True, exist_ok=True)
    scene = scene or bpy.context.scene
    with playing(obj, action) as (start, end):
        bpy.context.view_layer.objects.active = obj
        with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj], scene=scene):
            res = bpy.ops.export_anim.bvh(filepath=str(filepath), check_existing=False, frame_start=start,
                                          frame_end=end, rotate_mode='NATIVE', root_transform_only=True)
    return _check(res, filepath, "BVH")


def export_fbx(obj, action, filepath, include_children=True, scene=None):
    """FBX of obj (and its child meshes) with action baked as the file's one animation."""
    filepath = Path(filepath)
    filepath.parent.mkdir(parents=True, exist_ok=True)
    scene = scene or bpy.context.scene
    with playing(obj, action) as (start, end):
        objs = [obj] + ([c for c in obj.children if c.type == 'MESH'] if include_children else [])
        view_layer = bpy.context.view_layer
        for o in view_layer.objects:
            o.select_set(o in objs)
        view_layer.objects.active = obj
        keep = (scene.frame_start, scene.frame_end)
        scene.frame_start, scene.frame_end = start, end
        try:
            with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=objs, scene=scene):
                res = bpy.ops.export_scene.fbx(
                    filepath=str(filepath), check_existing=False, use_selection=True,
                    object_types={'ARMATURE', 'MESH'}, add_leaf_bones=False, bake_anim=True,
                    bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False,
                    bake_anim_force_startend_keying=True, bake_anim_step=1.0, bake_anim_simplify_factor=0.0)
        finally:
            scene.frame_start, scene.frame_end = keep
    return _check(res, filepath, "FBX")


def export_take(obj, action, filepath, **kwargs):
    """Export by file extension: .bvh or .fbx. Returns the Path written."""
    suffix = Path(filepath).suffix.lower()
    if suffix == ".bvh":
        return export_bvh(obj, action, filepath, **{k: v for k, v in kwargs.items() if k == "scene"})
    if suffix == ".fbx":
        return export_fbx(obj, action, filepath, **kwargs)
    raise InputError(f"cannot export to {suffix or 'a file without extension'}: use .bvh or .fbx",
                     path=filepath)

