"""Shared test set-up. Core tests never import bpy; Blender tests get it through the fixtures here.

Blender's user directories are redirected to a temporary folder before anything can import bpy,
so tests never read or write the developer's own Blender preferences or extensions.
"""
import importlib.util
import os
import signal
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEV_PACKAGE = "gaip_mocap_dev"  # the repo root imported as a package, the way Blender would

os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-test-blender-user-")


def load_extension_package():
    """Import the repository root (the extension) as package DEV_PACKAGE; returns the module."""
    if DEV_PACKAGE in sys.modules:
        return sys.modules[DEV_PACKAGE]
    spec = importlib.util.spec_from_file_location(
        DEV_PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[DEV_PACKAGE] = module
    try:
        spec.loader.exec_module(module)
        # The root __init__ imports the Blender layer lazily (in register); tests want it now.
        for sub in ("operators", "operators.armature", "operators.keyframing", "ui"):
            importlib.import_module(f"{DEV_PACKAGE}.{sub}")
    except BaseException:
        for name in [n for n in sys.modules if n == DEV_PACKAGE or n.startswith(DEV_PACKAGE + ".")]:
            del sys.modules[name]
        raise
    return module


def default_sigint():
    """Popen preexec_fn for tests that Ctrl-C a child: SIGINT back to its default in the child. A suite
    started as a background job of a non-interactive shell (CI runners, `nohup ... &`) inherits SIGINT
    ignored, and a Python started with SIGINT ignored never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="session")
def bpy():
    return pytest.importorskip("bpy")


@pytest.fixture(scope="session")
def extension(bpy):
    """The extension package, registered once for the session (unregistered at the end)."""
    ext = load_extension_package()
    ext.register()
    yield ext
    ext.unregister()


@pytest.fixture
def empty_scene(bpy):
    """A fresh empty file (factory settings, no add-ons disabled by it: read_homefile, not
    read_factory_settings)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return bpy.context.scene
