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


_REALTIME = {}


def realtime_shortfall():
    """None if this machine can generate six WitMotion streams at 60 Hz with room to spare, else why not.

    The real-time tests compare counts and rates against the wall clock; they only mean something where
    the simulator itself keeps up. Measured, not assumed: the time one simulator sample takes here."""
    if "why" not in _REALTIME:
        import time

        import numpy as np

        from gaip_mocap.gaip_blender.devices.simulator import Simulator
        from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
        t = np.arange(121)[:, None, None] / 60.0
        ori = axis_angle_to_matrix(0.5 * np.sin(t + np.zeros((6, 3))))
        sim = Simulator(ori, np.zeros((121, 6, 3)), protocol="witmotion", seed=0, calibration_phase=False)
        sim.port_bytes(0, 0.5)
        n, t0 = 60, time.perf_counter()
        for k in range(n):
            sim.port_bytes(k % 6, k / 60.0)
        per_sample = (time.perf_counter() - t0) / n
        share = per_sample * 6 * 60  # of one core, for six sensors at 60 Hz
        _REALTIME["why"] = None if share < 0.5 else (
            f"this machine is too slow for real-time checks: one simulated sample takes {per_sample * 1e3:.2f} ms, "
            f"so six sensors at 60 Hz need {share:.0%} of a core for the simulator alone")
    return _REALTIME["why"]


@pytest.fixture(autouse=True)
def _needs_real_time(request):
    if request.node.get_closest_marker("realtime") is not None:
        why = realtime_shortfall()
        if why:
            pytest.skip(why)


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
