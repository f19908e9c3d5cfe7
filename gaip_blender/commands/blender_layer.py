"""Reach the extension's Blender layer (operators/, ui/) from a command that runs bpy in-process.

Inside an installed extension gaip_blender is a subpackage of the extension package, which is
imported as is. From the source tree (`python -m gaip_blender ...`), gaip_blender is top-level and the
repository root (the extension root) is imported as package `gaip_mocap_cli`, the way Blender would
import it. Note the Blender layer then uses its own copy of gaip_blender (`ext.gaip_blender`): catch
errors with `ext.gaip_blender.errors`, not this module's.
"""
import importlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

CLI_PACKAGE = "gaip_mocap_cli"


def import_bpy(isolate=True):
    """Import bpy (once per process). With isolate, Blender's user dirs point at a temporary folder
    unless BLENDER_USER_RESOURCES is set, so a command never reads or writes the user's preferences."""
    if isolate and "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
        os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-cli-blender-user-")
    try:
        import bpy
    except ImportError as exc:
        from ..errors import GaipError
        raise GaipError(f"this command needs Blender's Python module bpy ({exc}); run it with the "
                        "project's venv (.venv/bin/python, bpy 5.0.1) or from Blender") from None
    return bpy


def load_extension():
    """The extension package with operators.baking, operators.keyframing, operators.armature loaded."""
    parts = __package__.split(".")  # [..., "gaip_blender", "commands"]
    if len(parts) > 2:
        ext = importlib.import_module(".".join(parts[:-2]))
    elif CLI_PACKAGE in sys.modules:
        ext = sys.modules[CLI_PACKAGE]
    else:
        root = Path(__file__).resolve().parents[2]
        spec = importlib.util.spec_from_file_location(CLI_PACKAGE, root / "__init__.py",
                                                      submodule_search_locations=[str(root)])
        ext = importlib.util.module_from_spec(spec)
        sys.modules[CLI_PACKAGE] = ext
        spec.loader.exec_module(ext)
    for sub in ("operators.armature", "operators.keyframing", "operators.baking"):
        importlib.import_module(f"{ext.__name__}.{sub}")
    return ext
