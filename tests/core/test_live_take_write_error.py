"""The disk fails mid-take (ENOSPC through an `os` wrapper in the take module, as in
test_take_disk_errors.py) while a LiveSession records from real pseudo-terminals: the session stops
recording by itself (no error per frame after it), says why in status(), hands the take over once as a
Recording, and the file reads back intact with every frame written before the failure."""
import errno
import time

import pytest

from gaip_mocap.gaip_blender import takefile
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.errors import GaipError
from gaip_mocap.gaip_blender.live.session import LiveSession, wait_until
from gaip_mocap.gaip_blender.takefile import read_take
from test_calibration import smooth_motion
from test_live_session import assert_take_is_rig_stream, rig_frames, specs, truth_calibration
from test_take_disk_errors import FailingOs

FRAMES_BEFORE = 40


@pytest.mark.parametrize("collect", ["tick", "stop"])
def test_disk_full_mid_take_stops_recording_and_keeps_the_take(tmp_path, monkeypatch, collect):
    ori, acc = smooth_motion(T=6 * 60)
    sim = Simulator(ori, acc, protocol="gaip", seed=7, calibration_phase=False).open()
    sess = LiveSession(specs(sim), calibration=truth_calibration(sim), keep_s=30.0).start()
    try:
        assert wait_until(lambda: sess.connected, 3.0)
        sim.start()
        assert wait_until(lambda: sess.rig.frames, 2.0)
        path = sess.record(tmp_path / "full.gtake")
        w = sess._writer
        budget = FRAMES_BEFORE * w.record_size + w.record_size // 2   # then a partial record, then ENOSPC
        # Frames keep arriving on the rig thread: hold the writer's lock while the wrapper goes in, so
        # no append is half-way through a write with the real `os`.
        with w._lock:
            before = w.frames
            monkeypatch.setattr(takefile, "os", FailingOs(budget, errno.ENOSPC))
        assert wait_until(lambda: sess.recording_failed, 3.0), "the session did not notice the failed write"
        assert not sess.recording
        st = sess.status()
        assert st["recording"] is None
        assert "No space left on device" in st["take_error"] and str(path) in st["take_error"]
        errors_then = sess.rig.callback_errors
        time.sleep(0.3)                                   # capture goes on, without an error a frame
        assert sess.rig.callback_errors == errors_then == 0
        assert sess.frames_seen > 0 and not sess.recording
        monkeypatch.undo()                                # the disk has room again
        with pytest.raises(GaipError):                    # the failed take is finished first
            sess.record(tmp_path / "next.gtake")

        rec = sess.take_failed_recording() if collect == "tick" else sess.stop_recording()
        assert rec.frames == before + FRAMES_BEFORE
        assert rec.path == path and rec.error == st["take_error"]
        assert sess.take_failed_recording() is None
        with pytest.raises(GaipError):
            sess.stop_recording()
        take = read_take(path, strict=True)               # no partial record, nothing damaged
        assert not take.complete and len(take) == rec.frames
        assert_take_is_rig_stream(take, rig_frames(sess, rec.first_frame, rec.frames))

        nxt = sess.record(tmp_path / "next.gtake")        # the next take records normally
        assert sess.status()["take_error"] == ""
        assert wait_until(lambda: sess.status()["recording"]["frames"] > 10, 2.0)
        rec2 = sess.stop_recording()
        assert not rec2.error and read_take(nxt).complete and len(read_take(nxt)) == rec2.frames
    finally:
        sess.stop()
        sim.close()
