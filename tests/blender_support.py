"""Helpers shared by the Blender tests (import bpy only inside the functions: core tests never need it)."""
import numpy as np


def world_heads(obj, names, frame=None):
    """World positions (N,3) of the named pose bones' heads as Blender evaluates them, at `frame` if given."""
    import bpy
    if frame is not None:
        bpy.context.scene.frame_set(frame)
    else:
        bpy.context.view_layer.update()
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mw = np.array(ev.matrix_world)
    heads = np.array([np.array(ev.pose.bones[n].head) for n in names])
    return heads @ mw[:3, :3].T + mw[:3, 3]


def import_back(path):
    """Import an exported .bvh / .fbx with Blender's importers, reading the file's own coordinates and
    times; returns (the one new armature, every new object)."""
    import bpy
    before = {o.name for o in bpy.data.objects}
    if str(path).lower().endswith(".bvh"):
        # Blender's BVH exporter writes its own z-up coordinates (it has no axis option): read them so
        res = bpy.ops.import_anim.bvh(filepath=str(path), rotate_mode='NATIVE', axis_forward='Y', axis_up='Z')
    else:
        # the FBX importer shifts animation by anim_offset frames (default 1): read the file's own times
        res = bpy.ops.import_scene.fbx(filepath=str(path), anim_offset=0.0)
    assert res == {'FINISHED'}, (path, res)
    new = [o for o in bpy.data.objects if o.name not in before]
    armatures = [o for o in new if o.type == 'ARMATURE']
    assert len(armatures) == 1, (path, [o.name for o in new])
    return armatures[0], new


def draw_recorded(panel_cls, context):
    """Run a panel's draw() with a layout that accepts every call (panels get no layout headless);
    returns the calls as (method name, args, kwargs)."""
    calls = []

    class Recorder:
        def __getattr__(self, name):
            def record(*args, **kwargs):
                calls.append((name, args, kwargs))
                return self
            return record

    panel_cls.draw(type("Panel", (), {"layout": Recorder()})(), context)
    return calls
