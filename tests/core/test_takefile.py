"""The .gtake take file: round trip, appends, calibration updates, crash recovery, damage handling."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import zlib
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.takefile import MAGIC, TakeWriter, identity_calibration, read_take

S = len(IMU_NAMES)


def frames(T, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(T, S, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.arange(T) / 60.0, q, rng.normal(size=(T, S, 3)).astype(np.float32)


def write(path, T=100, gt=False, **kw):
    t, q, a = frames(T)
    valid = np.ones((T, S), bool)
    valid[T // 2, 2] = False
    extra = {}
    if gt:
        extra = dict(gt_pose=np.tile(np.eye(3, dtype=np.float32), (T, 24, 1, 1)) * 0.5,
                     gt_trans=np.arange(T * 3, dtype=np.float32).reshape(T, 3))
    with TakeWriter(path, 60, IMU_NAMES, ground_truth=gt, **kw) as w:
        w.append_many(t, q, a, valid, **extra)
    return t, q, a, valid, extra


def test_round_trip_with_ground_truth(tmp_path):
    p = tmp_path / "a.gtake"
    t, q, a, valid, gt = write(p, gt=True, calibration=identity_calibration(S), metadata={"who": "test"})
    take = read_take(p)
    assert take.fps == 60 and take.sensor_labels == list(IMU_NAMES) and len(take) == 100
    assert np.array_equal(take.timestamps, t) and np.array_equal(take.quat, q) and np.array_equal(take.acc, a)
    assert np.array_equal(take.valid, valid) and not take.valid[50, 2]
    assert np.array_equal(take.gt_pose, gt["gt_pose"]) and np.array_equal(take.gt_trans, gt["gt_trans"])
    assert take.calibration["method"] == "identity" and take.metadata == {"who": "test"}
    assert take.complete and take.recovered_bytes == 0 and take.damaged_records == 0
    hdr = take.header
    assert hdr["version"] == 1 and hdr["units"]["acc"] == "m/s^2"


def test_without_ground_truth_and_single_appends(tmp_path):
    p = tmp_path / "live.gtake"
    t, q, a = frames(10)
    w = TakeWriter(p, 100, IMU_NAMES, fsync_interval=0)
    for i in range(4):
        w.append(t[i], q[i], a[i])
    w.update_calibration({"R_GI": np.eye(3), "note": "x" * 2000})  # spans many records
    for i in range(4, 10):
        w.append(t[i], q[i], a[i], valid=[True] * 5 + [False])
    w.add_metadata({"subject": "me"})
    w.close()
    w.close()  # idempotent
    take = read_take(p)
    assert take.gt_pose is None and take.gt_trans is None and len(take) == 10
    assert np.array_equal(take.quat, q) and take.valid[:4].all() and not take.valid[4:, 5].any()
    assert [f for f, _ in take.calibrations] == [4]
    assert take.calibration["note"] == "x" * 2000 and take.metadata == {"subject": "me"}
    with pytest.raises(InputError):
        w.append(t[0], q[0], a[0])


def test_refuses_to_overwrite_and_checks_shapes(tmp_path):
    p = tmp_path / "x.gtake"
    write(p)
    with pytest.raises(InputError, match="exists"):
        TakeWriter(p, 60, IMU_NAMES)
    assert len(read_take(p)) == 100  # untouched
    with TakeWriter(tmp_path / "y.gtake", 60, IMU_NAMES) as w:
        with pytest.raises(InputError, match="quat"):
            w.append(0.0, np.zeros((5, 4)), np.zeros((6, 3)))
        with pytest.raises(InputError, match="gt_pose"):
            w.append(0.0, np.zeros((6, 4)), np.zeros((6, 3)), gt_pose=np.zeros((24, 3, 3)), gt_trans=np.zeros(3))


@pytest.mark.parametrize("cut", [1, 7, 50, 191])
def test_truncated_tail_is_recovered(tmp_path, cut):
    p = tmp_path / "t.gtake"
    write(p, T=50)
    full = read_take(p)
    size = p.stat().st_size
    R = full.header["record_size"]
    data = p.read_bytes()
    # drop the end record and `cut` more bytes: a crash in the middle of writing frame records
    p.write_bytes(data[:size - R - cut])
    take = read_take(p)
    lost = -(-cut // R)
    assert len(take) == 50 - lost and not take.complete
    assert take.recovered_bytes == (size - R - cut) - (size - R - lost * R)
    assert np.array_equal(take.quat, full.quat[:50 - lost])


def test_bad_crc_at_end_recovered_in_middle_counted(tmp_path):
    p = tmp_path / "c.gtake"
    write(p, T=30)
    data = bytearray(p.read_bytes())
    R = read_take(p).header["record_size"]
    tail = bytearray(data)
    tail[-R - 10] ^= 0xFF  # last frame record (before the end record) ...
    p.write_bytes(bytes(tail[:-R]))  # ... and no end record: a torn last write
    take = read_take(p)
    assert len(take) == 29 and take.damaged_records == 0 and take.recovered_bytes == R
    mid = bytearray(data)
    mid[len(mid) - 10 * R + 30] ^= 0x01
    p.write_bytes(bytes(mid))
    take = read_take(p)
    assert len(take) == 29 and take.damaged_records == 1 and take.complete
    with pytest.raises(InputError, match="record"):
        read_take(p, strict=True)


def test_clear_errors_for_bad_files(tmp_path):
    p = tmp_path / "b.gtake"
    write(p, T=3)
    data = p.read_bytes()
    cases = {
        "version": data[:8] + np.array([2], "<u4").tobytes() + data[12:],
        "truncated": data[:40],
        "truncated take": data[:10],
        "not a GAIP take": b"hello world, this is text\n",
        "corrupt": data[:20] + bytes([data[20] ^ 0x20]) + data[21:],
    }
    for expect, blob in cases.items():
        p.write_bytes(blob)
        with pytest.raises(InputError, match=expect) as info:
            read_take(p)
        assert str(p) in str(info.value)
    with pytest.raises(InputError, match="cannot read"):
        read_take(tmp_path / "missing.gtake")


def test_header_is_self_describing(tmp_path):
    p = tmp_path / "h.gtake"
    write(p, T=2)
    data = p.read_bytes()
    assert data[:8] == MAGIC
    n = int(np.frombuffer(data, "<u4", 1, 12)[0])
    head = data[16:16 + n]
    assert zlib.crc32(head) == int(np.frombuffer(data, "<u4", 1, 16 + n)[0])
    hdr = json.loads(head)
    assert hdr["sensor_labels"] == list(IMU_NAMES)
    assert sum(np.dtype(t).itemsize * int(np.prod(s)) for _, t, s in hdr["record_fields"]) == hdr["record_size"]
    body = len(data) - 20 - n
    assert body == 3 * hdr["record_size"]  # two frames and the end record


def test_concurrent_calibration_updates_keep_records_whole(tmp_path):
    p = tmp_path / "thr.gtake"
    t, q, a = frames(2000)
    w = TakeWriter(p, 60, IMU_NAMES, fsync_interval=0.01)

    def calibrate():
        for k in range(20):
            w.update_calibration({"k": k, "pad": "y" * 500})

    th = threading.Thread(target=calibrate)
    th.start()
    for i in range(2000):
        w.append(t[i], q[i], a[i])
    th.join()
    w.close()
    take = read_take(p, strict=True)
    assert len(take) == 2000 and np.array_equal(take.quat, q)
    assert [c["k"] for _, c in take.calibrations] == list(range(20))
    firsts = [f for f, _ in take.calibrations]
    assert firsts == sorted(firsts)


CHILD = textwrap.dedent("""
    import sys, time, numpy as np
    from gaip_blender.takefile import TakeWriter
    w = TakeWriter(sys.argv[1], 60, ["s%d" % i for i in range(6)])
    q = np.tile([1.0, 0, 0, 0], (6, 1)); a = np.zeros((6, 3))
    i = 0
    while True:
        w.append(i / 60, q, a); i += 1
        print(i, flush=True)
        time.sleep(1 / 120)
""")


def test_killed_writer_loses_nothing_older_than_a_second(tmp_path):
    p = tmp_path / "crash.gtake"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(p)], stdout=subprocess.PIPE, text=True, env=env)
    appended = 0
    try:
        for line in child.stdout:
            appended = int(line)
            if appended >= 90:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    take = read_take(p)
    assert len(take) >= appended  # every frame the writer reported as appended is there
    assert not take.complete
    assert np.allclose(take.timestamps[:appended], np.arange(appended) / 60)


def test_reopen_continues_after_a_crash_and_after_a_clean_close(tmp_path):
    p = tmp_path / "r.gtake"
    t, q, a = frames(30)
    w = TakeWriter(p, 60, IMU_NAMES, calibration={"k": 0}, fsync_interval=0)
    w.append_many(t[:10], q[:10], a[:10])
    os.close(w._fd)  # simulate a crash: no end record ...
    with open(p, "ab") as fh:
        fh.write(b"\x00" * 77)  # ... and half a record
    w = TakeWriter.reopen(p, fsync_interval=0)
    assert w.frames == 10
    w.append_many(t[10:20], q[10:20], a[10:20])
    w.update_calibration({"k": 1})
    w.close()
    w = TakeWriter.reopen(p)
    w.append_many(t[20:], q[20:], a[20:])
    w.close()
    take = read_take(p, strict=True)
    assert len(take) == 30 and take.complete and np.array_equal(take.quat, q)
    assert [(f, c["k"]) for f, c in take.calibrations] == [(0, 0), (20, 1)]
    seq = np.frombuffer(p.read_bytes(), np.uint32, take.records * take.header["record_size"] // 4,
                        take.data_offset).reshape(take.records, -1)[:, 1]
    assert np.array_equal(seq, np.arange(take.records))  # sequence numbers carry on
