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
