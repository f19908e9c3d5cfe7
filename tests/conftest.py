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


# The simulator's share of a core below which the real-time tests run. They share the interpreter's lock
# with the session's reader threads and the engine: in a clean-clone run on a 2-core VM (2026-12-22) at a
# measured share of 0.44-0.50 the live-session and device tests dropped 23-267 frames or poses, even with
# the tiny engine, so the bound keeps a margin below that. That VM's speed also swings within minutes, so
# every real-time test measures again just before it runs, and the slowest of five rounds counts.
SIMULATOR_BOUND = 0.35


def simulator_share():
    """(share of one core that six WitMotion streams at 60 Hz take here, now; the time one sample takes, s):
    the slowest of five rounds of the simulator's own byte generation."""
    import time

    import numpy as np

    from gaip_mocap.gaip_blender.devices.simulator import Simulator
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    t = np.arange(121)[:, None, None] / 60.0
    ori = axis_angle_to_matrix(0.5 * np.sin(t + np.zeros((6, 3))))
    sim = Simulator(ori, np.zeros((121, 6, 3)), protocol="witmotion", seed=0, calibration_phase=False)
    sim.port_bytes(0, 0.5)
    rounds = []
    for _ in range(5):
        n, t0 = 30, time.perf_counter()
        for k in range(n):
            sim.port_bytes(k % 6, k / 60.0)
        rounds.append((time.perf_counter() - t0) / n)
        time.sleep(0.02)
    per_sample = max(rounds)
    return per_sample * 6 * 60, per_sample


def realtime_shortfall(share=None):
    """None if this machine can generate six WitMotion streams at 60 Hz with room to spare, else why not.

    The real-time tests compare counts and rates against the wall clock; they only mean something where
    the simulator itself keeps up. Measured, not assumed: the time one simulator sample takes here, now
    (simulator_share(), unless `share` brings that measurement)."""
    share, per_sample = share or simulator_share()
    if share < SIMULATOR_BOUND:
        return None
    return (f"this machine is too slow for real-time checks: one simulated sample takes {per_sample * 1e3:.2f} ms "
            f"(the slowest of five rounds), so six sensors at 60 Hz need {share:.0%} of a core for the simulator "
            f"alone (the bound is {SIMULATOR_BOUND:.0%})")


# What the simulator and a live engine may take of one core together, pushing at 60 Hz. They share the
# interpreter's lock with the session's reader threads. Measured on a 2-core VM (2026-12-22), the shipped
# engine's live session dropped 21-122 of 598 poses in some runs at a simulator share of 0.44-0.49 plus
# the engine's 0.12-0.2 (sensor anchoring on or off), while the tiny engine (about 0.03) kept up.
REALTIME_BUDGET = 0.45


def realtime_engine_shortfall(engine):
    """None if the simulator plus `engine`'s live stream fit REALTIME_BUDGET of a core at 60 Hz, else why
    not (the engine's share measured here: the median of 60 pushes after 30 to warm up)."""
    measured = simulator_share()
    why = realtime_shortfall(measured)
    if why:
        return why
    import time

    import numpy as np

    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    t = np.arange(90)[:, None, None] / 60.0
    ori = axis_angle_to_matrix(0.3 * np.sin(t + np.zeros((6, 3)))).astype(np.float32)
    acc = np.zeros((90, 6, 3), np.float32)
    stream, lat = engine.stream(), []
    for k in range(90):
        t0 = time.perf_counter()
        stream.push(ori[k], acc[k])
        lat.append(time.perf_counter() - t0)
    engine_share = float(np.median(lat[30:])) * 60
    if measured[0] + engine_share < REALTIME_BUDGET:
        return None
    return (f"this machine is too slow for real-time checks with this engine: the simulator needs "
            f"{measured[0]:.0%} of a core and the engine's live stream {engine_share:.0%} "
            f"(a push takes {engine_share / 60 * 1e3:.2f} ms), over the {REALTIME_BUDGET:.0%} they may share")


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
