"""bpy inside a developer command: import it with isolated user dirs, and reach the Blender helpers.

Commands import the Blender layer as ordinary packages of the development install (gaip_mocap.blender,
see pyproject.toml): one copy of every module, so an error raised by a helper is the same
gaip_mocap.gaip_blender.errors class the command catches.
"""
import os
import sys
import tempfile


def import_bpy(isolate=True):
    """Import bpy (once per process). With isolate, Blender's user dirs point at a temporary folder
    unless BLENDER_USER_RESOURCES is set, so a command never reads or writes the user's preferences."""
    if isolate and "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
        os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-cli-blender-user-")
    try:
        import bpy
    except ImportError as exc:
        from gaip_mocap.gaip_blender.errors import GaipError
        raise GaipError(f"this command needs Blender's Python module bpy ({exc}); run it with the "
                        "project's venv (.venv/bin/python, bpy 5.0.1) or from Blender") from None
    return bpy


def load_extension():
    """The extension package (gaip_mocap) with the Blender helpers the commands use imported."""
    import gaip_mocap
    from gaip_mocap.blender import armature, baking, export_take, keyframing  # noqa: F401
    return gaip_mocap
