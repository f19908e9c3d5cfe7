"""Shared test set-up. Core tests never import bpy; Blender tests get it through the fixtures here.

Blender's user directories are redirected to a temporary folder before anything can import bpy,
so tests never read or write the developer's own Blender preferences or extensions.
"""
import os
import signal
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="gaip-test-blender-user-")


def load_extension_package():
    """The extension package under its development name (gaip_mocap, the editable install of
    pyproject.toml), with its Blender layer imported: the root __init__ imports it lazily, in register."""
    import gaip_mocap
    from gaip_mocap import operators, ui  # noqa: F401
    from gaip_mocap.blender import armature, keyframing  # noqa: F401
    return gaip_mocap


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
