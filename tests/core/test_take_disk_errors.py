"""A full disk or a read-only take folder, when recording starts or in the middle of it: a clear
message (TakeWriteError, an InputError naming the file and the OS reason), the writer stops cleanly
(further appends raise the same error, close() releases the file), and what was written is intact:
the take reads back with every frame appended before the failure, no partial record, no damage.

Real conditions where this machine allows (we are root): a 64 KiB tmpfs for the full disk and a
read-only tmpfs for the read-only folder. A folder turning read-only mid-take (a USB stick or share
remounted read-only) cannot be made with open files on it, so that case, fsync failures, and (as a
fallback when mounting is refused) the full disk are simulated by an `os` wrapper in the take module
that fails os.write / os.fsync after N bytes with the real errno.
"""
import errno
import os
import subprocess
import types
import uuid

import numpy as np
import pytest

from gaip_mocap.gaip_blender import takefile
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.takefile import TakeWriteError, TakeWriter, read_take

LABELS = [f"s{i}" for i in range(6)]


def frame(i):
    q = np.zeros((6, 4), np.float32)
    q[:, 0] = np.cos(0.01 * i)
    q[:, 1] = np.sin(0.01 * i)
    return q, np.full((6, 3), i, np.float32)


def _mount(folder, options):
    folder.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, f"gaiptest-{uuid.uuid4().hex[:8]}", str(folder)],
                       capture_output=True, text=True)
    return r.returncode == 0


@pytest.fixture()
def tiny_disk(tmp_path):
    """A real 64 KiB filesystem, or skip when this machine refuses to mount one."""
    folder = tmp_path / "disk"
    if not _mount(folder, "size=64k"):
        pytest.skip("cannot mount a tmpfs here (not root?); the simulated ENOSPC tests cover this")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture()
def readonly_folder(tmp_path):
    folder = tmp_path / "ro"
    if not _mount(folder, "size=64k,ro"):
        pytest.skip("cannot mount a read-only tmpfs here")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


class FailingOs(types.SimpleNamespace):
    """Stands in for `os` inside gaip_blender.takefile: writes fail with `err` once `budget` bytes
    have been written (a partial write first, like a filling disk); fsync fails when fsync_err is set."""

    def __init__(self, budget, err=errno.ENOSPC, fsync_err=None):
        super().__init__()
        self.budget, self.err, self.fsync_err = budget, err, fsync_err

    def __getattr__(self, name):
        return getattr(os, name)

    def write(self, fd, data):
        if self.budget <= 0:
            raise OSError(self.err, os.strerror(self.err))
        n = os.write(fd, bytes(data[:self.budget]))
        self.budget -= n
        return n

    def fsync(self, fd):
        if self.fsync_err:
            raise OSError(self.fsync_err, os.strerror(self.fsync_err))
        return os.fsync(fd)


def record_until_failure(writer, limit=100_000):
    """Append frames until the writer fails; returns (frames appended OK, the error)."""
    for i in range(limit):
        try:
            writer.append(i / 60, *frame(i))
        except TakeWriteError as exc:
            return i, exc
    raise AssertionError("the disk never filled up")


def assert_intact(path, n, complete=False):
    take = read_take(path, strict=True)  # strict: no partial record, no damaged record
    assert len(take) == n and take.complete is complete
    for i in sorted({0, n // 2, n - 1} - {-1}) if n else ():
        np.testing.assert_array_equal(take.quat[i], frame(i)[0])
        np.testing.assert_array_equal(take.acc[i], frame(i)[1])
    return take


def assert_stopped_cleanly(writer, error):
    assert writer.failed is error
    with pytest.raises(TakeWriteError):
        writer.append(0.0, *frame(0))
    with pytest.raises(TakeWriteError):
        writer.update_calibration({"method": "late"})
    writer.close()  # releases the file, no second error
    writer.close()


def test_real_full_disk_mid_take(tiny_disk):
    path = tiny_disk / "take.gtake"
    w = TakeWriter(path, 60, LABELS, fsync_interval=0)
    n, err = record_until_failure(w)
    assert "No space left on device" in str(err) and str(path) in str(err) and isinstance(err, InputError)
    assert f"{n} frames before it are intact" in str(err)
    assert n > 100
    assert_stopped_cleanly(w, err)
    assert_intact(path, n)


def test_real_full_disk_during_a_bulk_append(tiny_disk):
    path = tiny_disk / "bulk.gtake"
    w = TakeWriter(path, 60, LABELS, fsync_interval=0)
    w.append_many(np.arange(10) / 60, np.stack([frame(i)[0] for i in range(10)]),
                  np.stack([frame(i)[1] for i in range(10)]))
    T = 5000
    with pytest.raises(TakeWriteError) as info:
        w.append_many(np.arange(10, 10 + T) / 60, np.stack([frame(i)[0] for i in range(10, 10 + T)]),
                      np.stack([frame(i)[1] for i in range(10, 10 + T)]), chunk=64)
    n = w.frames
    assert 10 <= n < 10 + T
    assert_stopped_cleanly(w, info.value)
    assert_intact(path, n)


def test_real_full_disk_at_start(tiny_disk):
    filler = tiny_disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError as exc:
        assert exc.errno == errno.ENOSPC
    finally:
        os.close(fd)
    path = tiny_disk / "take.gtake"
    with pytest.raises(TakeWriteError, match="cannot start the take: No space left") as info:
        TakeWriter(path, 60, LABELS)
    assert str(path) in str(info.value)
    assert not path.exists()  # no empty take left behind
    filler.unlink()
    with TakeWriter(path, 60, LABELS, fsync_interval=0) as w:  # space again: recording works
        w.append(0.0, *frame(0))
    assert_intact(path, 1, complete=True)


def test_real_read_only_folder_at_start(readonly_folder):
    path = readonly_folder / "take.gtake"
    with pytest.raises(InputError, match="Read-only file system") as info:
        TakeWriter(path, 60, LABELS)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("err,text", [(errno.ENOSPC, "No space left"), (errno.EROFS, "Read-only file system"),
                                      (errno.EIO, "Input/output error")])
@pytest.mark.parametrize("budget_frames", [0.5, 37.3, 200])
def test_simulated_write_failure_mid_take(tmp_path, monkeypatch, err, text, budget_frames):
    path = tmp_path / "take.gtake"
    w = TakeWriter(path, 60, LABELS, fsync_interval=0)
    w.update_calibration({"method": "first"})
    monkeypatch.setattr(takefile, "os", FailingOs(int(budget_frames * w.record_size), err))
    n, exc = record_until_failure(w)
    assert n == int(budget_frames)  # the partial record was not counted and is cut off
    assert text in str(exc) and str(path) in str(exc)
    assert_stopped_cleanly(w, exc)
    monkeypatch.undo()
    take = assert_intact(path, n)
    assert take.calibrations[-1][1] == {"method": "first"}


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_simulated_failure_at_start(tmp_path, monkeypatch, err):
    monkeypatch.setattr(takefile, "os", FailingOs(100, err))
    path = tmp_path / "take.gtake"
    with pytest.raises(TakeWriteError, match=f"cannot start the take: {os.strerror(err)}"):
        TakeWriter(path, 60, LABELS)
    monkeypatch.undo()
    assert not path.exists()


def test_failed_background_fsync_stops_the_next_append(tmp_path, monkeypatch):
    path = tmp_path / "take.gtake"
    w = TakeWriter(path, 60, LABELS, fsync_interval=0.01)
    for i in range(5):
        w.append(i / 60, *frame(i))
    fake = FailingOs(10 ** 9, fsync_err=errno.EIO)
    monkeypatch.setattr(takefile, "os", fake)
    w.append(5 / 60, *frame(5))  # dirty: the fsync thread will try and fail
    for _ in range(200):
        if w._sync_error is not None:
            break
        import time
        time.sleep(0.01)
    with pytest.raises(TakeWriteError, match="Input/output error"):
        w.append(6 / 60, *frame(6))
    w.close()
    monkeypatch.undo()
    assert_intact(path, 6)


def test_failure_when_closing_is_reported_and_frames_stay(tmp_path, monkeypatch):
    path = tmp_path / "take.gtake"
    w = TakeWriter(path, 60, LABELS, fsync_interval=0)
    for i in range(20):
        w.append(i / 60, *frame(i))
    monkeypatch.setattr(takefile, "os", FailingOs(0, errno.ENOSPC))
    with pytest.raises(TakeWriteError, match="No space left"):
        w.close()
    monkeypatch.undo()
    w.close()
    assert_intact(path, 20, complete=False)
    with TakeWriter.reopen(path, fsync_interval=0) as w2:  # space again: the take can be finished
        w2.append(20 / 60, *frame(20))
    assert_intact(path, 21, complete=True)
