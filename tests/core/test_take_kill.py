"""SIGKILL the recording process at random moments during a simulated take, 20 times.

Each child records a take the way a live session does (TakeWriter, one append per 60 Hz frame,
a calibration update and metadata mid-take, the default 0.5 s fsync thread) and reports every frame
index on stdout right after its append returned. The test kills it 1.0-1.6 s into the recording
(20 children, 10 at a time, so the whole test takes a few seconds). Then every take file must read
back, hold every frame the child had reported (in particular every frame older than 1 s before the
kill), byte-for-byte equal to what was appended, with no damaged record, and TakeWriter.reopen must
continue it. Note: SIGKILL leaves the OS page cache intact; a power cut is what fsync_interval covers.
"""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.takefile import TakeWriter, read_take

ROOT = Path(__file__).resolve().parents[2]
KILLS = 20
PARALLEL = 10
FPS = 60.0

CHILD = r"""
import sys, time
import numpy as np
from gaip_blender.takefile import TakeWriter, identity_calibration
from test_take_kill import frame

path = sys.argv[1]
w = TakeWriter(path, 60, [f"s{i}" for i in range(6)], calibration=identity_calibration(6), metadata={"name": "kill"})
print("ready", flush=True)
t0 = time.perf_counter()
i = 0
while True:
    q, a, v = frame(i)
    w.append(i / 60, q, a, v)
    print(i, flush=True)
    if i == 30:
        w.update_calibration({"method": "mid-take", "R_GI": np.eye(3)})
        w.add_metadata({"note": "after 30 frames"})
        print("cal", flush=True)
    i += 1
    time.sleep(max(0.0, t0 + i / 60 - time.perf_counter()))
"""


def frame(i):
    """Deterministic frame i: unit quaternions, accelerations and validity the test can recompute."""
    k = np.arange(6)
    ang = 0.01 * i + 0.3 * k
    q = np.stack([np.cos(ang), np.sin(ang), 0.1 * np.sin(3 * ang), 0 * ang], -1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    a = np.stack([np.full(6, i * 0.25), k * 1.5, np.sin(ang)], -1)
    v = (i + k) % 7 != 0
    return q.astype(np.float32), a.astype(np.float32), v


class Child:
    def __init__(self, path):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(Path(__file__).parent)]))
        self.path = path
        self.proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env=env, text=True)
        self.ready = threading.Event()
        self.reports = []  # (perf_counter when read, frame index)
        self.cal_reported = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.proc.stdout:
            line = line.strip()
            if line == "ready":
                self.t_ready = time.perf_counter()
                self.ready.set()
            elif line == "cal":
                self.cal_reported = True
            elif line.isdigit():
                self.reports.append((time.perf_counter(), int(line)))

    def kill(self):
        self.t_kill = time.perf_counter()
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(5)
        self._thread.join(5)


def check_take(child):
    take = read_take(child.path)
    reported = [i for _, i in child.reports]
    old = [i for t, i in child.reports if t <= child.t_kill - 1.0]
    assert reported, "the child never reported a frame"
    assert old, "kill came less than 1 s after the first frame"
    assert take.damaged_records == 0 and not take.complete
    n = len(take)
    assert n >= reported[-1] + 1, f"{child.path.name}: {n} frames on disk, {reported[-1] + 1} were appended"
    assert n <= reported[-1] + 2  # at most the one append in flight when it died
    want = [frame(i) for i in range(n)]
    np.testing.assert_array_equal(take.quat, np.stack([w[0] for w in want]))
    np.testing.assert_array_equal(take.acc, np.stack([w[1] for w in want]))
    np.testing.assert_array_equal(take.valid, np.stack([w[2] for w in want]))
    np.testing.assert_array_equal(take.timestamps, np.arange(n) / FPS)
    if child.cal_reported:
        assert [c.get("method") for _, c in take.calibrations] == ["identity", "mid-take"]
        assert take.calibrations[1][0] == 31 and take.metadata["note"] == "after 30 frames"
    return n, len(old)


def test_sigkill_during_take_loses_no_appended_frame(tmp_path):
    rng = np.random.default_rng(8)
    delays = rng.uniform(1.0, 1.6, KILLS)
    results = []
    for start in range(0, KILLS, PARALLEL):
        children = [Child(tmp_path / f"take{k}.gtake") for k in range(start, min(start + PARALLEL, KILLS))]
        try:
            for c in children:
                assert c.ready.wait(20), c.proc.stderr.read() if c.proc.poll() is not None else "child not ready"
            order = sorted(zip(delays[start:start + len(children)], range(len(children))))
            for delay, k in order:
                c = children[k]
                # kill delay after the first appended frame, so "older than 1 s" frames exist
                while not c.reports and time.perf_counter() - c.t_ready < 10:
                    time.sleep(0.005)
                wait = c.reports[0][0] + delay - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                c.kill()
        finally:
            for c in children:
                if c.proc.poll() is None:
                    c.proc.kill()
                    c.proc.wait(5)
        for c in children:
            assert c.proc.returncode == -signal.SIGKILL
            results.append(check_take(c))
    assert len(results) == KILLS
    # the take goes on after the crash: reopen, append, close cleanly
    path = tmp_path / "take0.gtake"
    n = len(read_take(path))
    with TakeWriter.reopen(path, fsync_interval=0) as w:
        for i in range(n, n + 10):
            w.append(i / FPS, *frame(i))
    take = read_take(path, strict=True)
    assert take.complete and len(take) == n + 10
    np.testing.assert_array_equal(take.quat[-1], frame(n + 9)[0])


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
