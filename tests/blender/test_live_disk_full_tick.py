"""Blender side of a take the disk stops mid-capture (ENOSPC through an `os` wrapper in the take
module): the next live tick lists the take (every frame written before the failure), keeps the error
for the panel, and capture goes on; the next Record clears it."""
import errno
import os
import types

import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from onnx_fixture import tiny_model  # noqa: E402,F401
from test_live_capture import draw_panels, live_scene, sim, tick_until  # noqa: E402,F401

ext = load_extension_package()
pytestmark = pytest.mark.blender
live_runtime = ext.blender.live_runtime


class FailingOs(types.SimpleNamespace):
    """`os` for the take module: os.write fails with ENOSPC once `budget` bytes are written."""

    def __init__(self, budget):
        super().__init__(budget=budget)

    def __getattr__(self, name):
        return getattr(os, name)

    def write(self, fd, data):
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = os.write(fd, bytes(data[:self.budget]))
        self.budget -= n
        return n


def test_disk_full_mid_take_is_listed_reported_and_capture_goes_on(live_scene, sim, tmp_path, monkeypatch):
    scene, obj = live_scene
    s = scene.gaip_live
    s.ports = sim.paths[0]
    s.take_name = "full"
    assert bpy.ops.gaip.live_connect() == {'FINISHED'}
    rt = live_runtime.get()
    sess = rt.session
    assert tick_until(lambda: sess.connected, 3.0)
    sim.start()
    assert bpy.ops.gaip.live_record() == {'FINISHED'}
    w = sess._writer
    # Frames keep arriving on the rig thread: hold the writer's lock while the wrapper goes in, so no
    # append is half-way through a write with the real `os` (that frame would land as a 26th).
    with w._lock:
        before = w.frames
        monkeypatch.setattr(ext.gaip_blender.takefile, "os", FailingOs(25 * w.record_size + 7))
    assert tick_until(lambda: rt.take_error, 3.0), "the tick did not pick up the failed take"
    monkeypatch.undo()
    assert not sess.recording and not sess.recording_failed
    path = tmp_path / "takes" / "full_001.gtake"
    assert "No space left on device" in rt.take_error and str(path) in rt.take_error
    take = ext.gaip_blender.takefile.read_take(path, strict=True)
    assert len(take) == before + 25 and not take.complete
    assert len(s.takes) == 1 and s.takes[0].frames == len(take) and s.takes[0].filepath == str(path)
    texts = draw_panels(bpy.context)
    assert any("No space left" in t for t in texts)
    frames = sess.frames_seen
    assert tick_until(lambda: sess.frames_seen > frames + 10, 2.0)   # capture goes on
    assert sess.rig.callback_errors == 0
    assert bpy.ops.gaip.live_stop() == {'CANCELLED'}                  # nothing left to stop
    assert bpy.ops.gaip.live_record() == {'FINISHED'}
    assert rt.take_error == "" and sess.recording
