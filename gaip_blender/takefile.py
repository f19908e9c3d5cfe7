"""The take file (.gtake): raw six-IMU recordings, optionally with ground truth. Format: docs/take-format.md.

A length-prefixed JSON header, then fixed-size little-endian records, each ending in a CRC-32.
Frame records carry one frame; JSON records (calibration updates, metadata) span as many records as
they need; an end record marks a clean close. Appends reach the OS at once (a killed process loses
nothing it appended); the file is fsynced at least every `fsync_interval` seconds.
"""
import json
import os
import re
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .importers.recording import check_fps

MAGIC = b"GTAKE\r\n\x1a"
VERSION = 1
EXTENSION = ".gtake"
_PREFIX = len(MAGIC) + 8  # magic, u32 version, u32 header length

TAG_FRAME = int.from_bytes(b"FRM1", "little")
TAG_JSON = int.from_bytes(b"JSN1", "little")
TAG_END = int.from_bytes(b"END1", "little")
JSON_KINDS = {1: "calibration", 2: "metadata"}
_KIND_IDS = {v: k for k, v in JSON_KINDS.items()}
_JSON_HEAD = 20  # tag, seq, kind, part(u16), nparts(u16), nbytes
MAX_HEADER = 16 << 20


def frame_fields(n_sensors, ground_truth):
    """Record layout as [name, numpy dtype string, shape]; stored in the header so files self-describe."""
    pad = (-n_sensors) % 4
    out = [["tag", "<u4", []], ["seq", "<u4", []], ["t", "<f8", []],
           ["quat", "<f4", [n_sensors, 4]], ["acc", "<f4", [n_sensors, 3]], ["valid", "u1", [n_sensors]]]
    if pad:
        out.append(["pad", "u1", [pad]])
    if ground_truth:
        out += [["gt_pose", "<f4", [24, 3, 3]], ["gt_trans", "<f4", [3]]]
    out.append(["crc", "<u4", []])
    return out


def _dtype(fields_):
    return np.dtype([(n, t, tuple(s)) for n, t, s in fields_])


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _dumps(obj):
    return json.dumps(obj, default=_json_default, separators=(",", ":")).encode("utf-8")


def identity_calibration(n_sensors):
    """Calibration of synthesised takes: raw orientations already are model-frame bone orientations."""
    return {"method": "identity", "R_GI": np.eye(3).tolist(),
            "R_BS": [np.eye(3).tolist()] * n_sensors, "acc_offset": [[0.0, 0.0, 0.0]] * n_sensors}


class TakeWriteError(InputError):
    """Writing a take failed (disk full, read-only or vanished folder, I/O error). The writer has
    stopped: every frame appended before the failure is intact in the file (a partial record is cut
    off), further appends raise this error again, close() releases the file."""


class TakeWriter:
    """Append frames to a new take file. One thread appends; update_calibration may come from another.

    TakeWriter(path, fps, sensor_labels, calibration=None, metadata=None, ground_truth=False,
    fsync_interval=0.5, overwrite=False). Refuses to replace an existing file unless overwrite=True.
    A write that fails raises TakeWriteError (an InputError) and stops the writer cleanly.
    """

    def __init__(self, path, fps, sensor_labels, calibration=None, metadata=None, ground_truth=False,
                 fsync_interval=0.5, overwrite=False):
        self.path = Path(path)
        self.fps = check_fps(fps, self.path)
        self.sensor_labels = [str(s) for s in sensor_labels]
        if not self.sensor_labels:
            raise InputError("a take needs at least one sensor", path=self.path, field="sensor_labels")
        self.n_sensors = len(self.sensor_labels)
        self.ground_truth = bool(ground_truth)
        self._fields = frame_fields(self.n_sensors, self.ground_truth)
        self._dtype = _dtype(self._fields)
        self.record_size = self._dtype.itemsize
        header = {
            "format": "gaip-take", "version": VERSION, "fps": self.fps,
            "sensor_labels": self.sensor_labels,
            "units": {"t": "s since take start", "quat": "unit quaternion w,x,y,z",
                      "acc": "m/s^2", "gt_trans": "m"},
            "frames": {
                "quat": "raw sensor orientation: sensor frame -> the sensor's world frame",
                "acc": "raw free acceleration (gravity removed) in the sensor's world frame",
                "gt_pose": "SMPL local joint rotations (24,3,3), column vectors",
                "gt_trans": "SMPL root translation; pelvis = rest pelvis offset + gt_trans",
                "model": "SMPL: +x subject's left, +y up, +z forward",
            },
            "calibration": calibration, "metadata": dict(metadata or {}),
            "ground_truth": self.ground_truth, "record_size": self.record_size,
            "record_fields": self._fields,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        head = _dumps(header)
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL) | getattr(os, "O_BINARY", 0)
        try:
            self._fd = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise InputError("take file already exists; not overwriting it", path=self.path) from None
        except OSError as exc:
            raise InputError(f"cannot create take file: {exc.strerror}", path=self.path) from None
        self._size = 0
        try:
            self._write(MAGIC + np.array([VERSION, len(head)], "<u4").tobytes() + head
                        + np.array([zlib.crc32(head)], "<u4").tobytes())
            _fsync(self)
        except TakeWriteError as exc:  # nothing recorded yet: leave no empty take behind
            os.close(self._fd)
            try:
                os.unlink(self.path)
            except OSError:
                pass
            raise TakeWriteError(f"cannot start the take: {exc.reason}", path=self.path) from None
        self._start(0, 0, fsync_interval)

    @classmethod
    def reopen(cls, path, fsync_interval=0.5):
        """Continue appending to an existing take (e.g. after a crash): a damaged tail and the end
        record are cut off, sequence numbers and the frame count carry on."""
        path = Path(path)
        take = read_take(path)
        h = take.header
        self = cls.__new__(cls)
        self.path, self.fps, self.sensor_labels = path, float(h["fps"]), list(h["sensor_labels"])
        self.n_sensors, self.ground_truth = len(self.sensor_labels), bool(h.get("ground_truth"))
        self._fields = h["record_fields"]
        self._dtype = _dtype(self._fields)
        self.record_size = self._dtype.itemsize
        records = take.records
        if records:
            with open(path, "rb") as fh:
                fh.seek(take.data_offset + (records - 1) * self.record_size)
                if int(np.frombuffer(fh.read(4), "<u4")[0]) == TAG_END:
                    records -= 1  # appends continue where the clean close left off
        size = take.data_offset + records * self.record_size
        try:
            self._fd = os.open(path, os.O_WRONLY | getattr(os, "O_BINARY", 0))
            os.ftruncate(self._fd, size)
            os.lseek(self._fd, size, os.SEEK_SET)
        except OSError as exc:
            raise InputError(f"cannot reopen take file: {exc.strerror}", path=path) from None
        self._size = size
        self._failed = None
        self._start(records, len(take), fsync_interval)
        return self

    def _start(self, seq, frames, fsync_interval):
        self._failed = None
        self._sync_error = None
        self._lock = threading.Lock()
        self._seq = seq
        self.frames = frames
        self._closed = False
        self._dirty = False
        self._stop = threading.Event()
        self._syncer = None
        if fsync_interval:
            self._syncer = threading.Thread(target=self._sync_loop, args=(float(fsync_interval),),
                                            name="gtake-fsync", daemon=True)
            self._syncer.start()

    # -- internals
    def _write(self, data):
        if getattr(self, "_failed", None) is not None:
            raise self._failed
        if getattr(self, "_sync_error", None) is not None:
            self._fail(self._sync_error, 0)
        view = memoryview(data)
        done = 0
        try:
            while done < len(view):
                done += os.write(self._fd, view[done:])
        except OSError as exc:
            self._fail(exc, done)
        self._size += len(view)
        self._dirty = True

    def _fail(self, exc, partial):
        """Stop the writer after a failed write; cut off a partially written record."""
        if partial:
            try:
                os.ftruncate(self._fd, self._size)
            except OSError:
                pass  # the reader drops a partial tail anyway
        reason = f"{exc.strerror or exc} (errno {exc.errno})" if isinstance(exc, OSError) else str(exc)
        self._failed = TakeWriteError(f"cannot write the take file: {reason}; recording stopped, the "
                                      f"{getattr(self, 'frames', 0)} frames before it are intact", path=self.path)
        self._failed.reason = reason
        raise self._failed from None

    def _sync_loop(self, interval):
        while not self._stop.wait(interval):
            if self._dirty:
                self._dirty = False
                try:
                    os.fsync(self._fd)
                except OSError as exc:
                    self._sync_error = exc  # reported by the next write or close

    def _seal(self, rec):
        """Fill seq and CRC of a structured record array in place; returns its bytes."""
        rec["seq"] = np.arange(self._seq, self._seq + len(rec), dtype=np.uint32)
        self._seq += len(rec)
        raw = rec.view(np.uint8).reshape(len(rec), self.record_size)
        crc = np.fromiter((zlib.crc32(row) for row in raw[:, :-4]), dtype="<u4", count=len(rec))
        rec["crc"] = crc
        return rec.tobytes()

    def _check_open(self):
        if self._closed:
            raise InputError("take file is closed", path=self.path)

    # -- public
    def append(self, t, quat, acc, valid=None, gt_pose=None, gt_trans=None):
        """One frame: quat (S,4) wxyz, acc (S,3), valid (S,) bool (default all True)."""
        self.append_many(np.asarray([t], dtype=np.float64), np.asarray(quat)[None], np.asarray(acc)[None],
                         None if valid is None else np.asarray(valid)[None],
                         None if gt_pose is None else np.asarray(gt_pose)[None],
                         None if gt_trans is None else np.asarray(gt_trans)[None])

    def append_many(self, t, quat, acc, valid=None, gt_pose=None, gt_trans=None, chunk=8192):
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        T, S = len(t), self.n_sensors
        want = {"quat": (T, S, 4), "acc": (T, S, 3), "valid": (T, S), "gt_pose": (T, 24, 3, 3), "gt_trans": (T, 3)}
        arrays = {"quat": quat, "acc": acc, "valid": valid, "gt_pose": gt_pose, "gt_trans": gt_trans}
        if self.ground_truth != (gt_pose is not None) or self.ground_truth != (gt_trans is not None):
            raise InputError("this take was opened with ground_truth=%s" % self.ground_truth,
                             path=self.path, field="gt_pose")
        for name, arr in arrays.items():
            if arr is not None and np.shape(arr) != want[name]:
                raise InputError(f"expected shape {want[name]}, got {np.shape(arr)}", path=self.path, field=name)
        rec = np.zeros(T, self._dtype)
        rec["tag"] = TAG_FRAME
        rec["t"] = t
        rec["quat"] = quat
        rec["acc"] = acc
        rec["valid"] = 1 if valid is None else np.asarray(valid, dtype=bool)
        if self.ground_truth:
            rec["gt_pose"] = gt_pose
            rec["gt_trans"] = gt_trans
        with self._lock:
            self._check_open()
            for i in range(0, T, chunk):
                part = rec[i:i + chunk]
                self._write(self._seal(part))
                self.frames += len(part)

    def _append_json(self, kind, obj):
        payload = _dumps(obj)
        room = self.record_size - _JSON_HEAD - 4
        parts = [payload[i:i + room] for i in range(0, len(payload), room)] or [b""]
        if len(parts) > 0xFFFF:
            raise InputError("JSON block too large for this take's record size", path=self.path, field=kind)
        buf = np.zeros((len(parts), self.record_size), np.uint8)
        for k, part in enumerate(parts):
            buf[k, :_JSON_HEAD] = np.frombuffer(
                np.array([TAG_JSON, 0, _KIND_IDS[kind]], "<u4").tobytes()
                + np.array([k, len(parts)], "<u2").tobytes() + np.array([len(part)], "<u4").tobytes(), np.uint8)
            buf[k, _JSON_HEAD:_JSON_HEAD + len(part)] = np.frombuffer(part, np.uint8)
        with self._lock:
            self._check_open()
            self._write(self._seal(buf.view(self._dtype).reshape(-1)))

    def update_calibration(self, calibration):
        """Calibration in force from the next appended frame on (dict, JSON-serialisable, numpy ok)."""
        self._append_json("calibration", calibration)

    def add_metadata(self, metadata):
        """Merged over the header's metadata when read."""
        self._append_json("metadata", dict(metadata))

    @property
    def failed(self):
        """The TakeWriteError that stopped this writer, or None."""
        return self._failed

    def flush(self):
        with self._lock:
            if not self._closed and self._failed is None:
                _fsync(self)
                self._dirty = False

    def close(self):
        """Write the end record and release the file. After an earlier write failure it only releases
        the file (the take stays readable, marked incomplete); a failure here raises TakeWriteError."""
        error = None
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._failed is None:
                end = np.zeros(1, self._dtype)
                end.view(np.uint8)[:12] = np.frombuffer(np.array([TAG_END, 0, self.frames], "<u4").tobytes(),
                                                        np.uint8)
                try:
                    self._write(self._seal(end))
                    _fsync(self)
                except TakeWriteError as exc:
                    error = exc
        self._stop.set()
        if self._syncer is not None:
            self._syncer.join()
        os.close(self._fd)
        if error is not None:
            raise error

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _fsync(writer):
    try:
        os.fsync(writer._fd)
    except OSError as exc:
        writer._fail(exc, 0)


@dataclass
class Take:
    path: Path
    fps: float
    sensor_labels: list
    timestamps: np.ndarray          # (T,) float64 seconds
    quat: np.ndarray                # (T,S,4) float32 raw wxyz
    acc: np.ndarray                 # (T,S,3) float32 raw free acceleration m/s^2
    valid: np.ndarray               # (T,S) bool
    calibration: dict = None        # the latest calibration (header's, or the last update)
    metadata: dict = field(default_factory=dict)
    gt_pose: np.ndarray = None      # (T,24,3,3) float32 or None
    gt_trans: np.ndarray = None     # (T,3) float32 or None
    header: dict = field(default_factory=dict)
    calibrations: list = field(default_factory=list)  # [(first frame, dict)] in file order
    complete: bool = False          # closed cleanly (end record present)
    recovered_bytes: int = 0        # bytes of a damaged/partial tail that were dropped
    damaged_records: int = 0        # records with a bad CRC before the tail, dropped
    records: int = 0                # records up to the last good one (all kinds)
    data_offset: int = 0            # byte offset of the first record

    def __len__(self):
        return len(self.timestamps)


def _read_header(buf, path):
    if len(buf) < _PREFIX:
        if MAGIC.startswith(bytes(buf[:len(MAGIC)])) and len(buf) > 0:
            raise InputError(f"truncated take file ({len(buf)} bytes, header incomplete)", path=path)
        raise InputError("not a GAIP take file (too short)", path=path)
    if bytes(buf[:len(MAGIC)]) != MAGIC:
        raise InputError("not a GAIP take file (bad magic)", path=path)
    version, hlen = np.frombuffer(buf, "<u4", 2, len(MAGIC))
    if version != VERSION:
        raise InputError(f"unsupported take format version {int(version)} (this build reads {VERSION})",
                         path=path, field="version")
    if hlen > MAX_HEADER:
        raise InputError(f"header length {int(hlen)} is implausible", path=path, field="header")
    end = _PREFIX + int(hlen)
    if len(buf) < end + 4:
        raise InputError(f"truncated take file (header needs {end + 4} bytes, file has {len(buf)})", path=path)
    head = bytes(buf[_PREFIX:end])
    if zlib.crc32(head) != int(np.frombuffer(buf, "<u4", 1, end)[0]):
        raise InputError("take header is corrupt (CRC mismatch)", path=path, field="header")
    try:
        header = json.loads(head.decode("utf-8"))
    except (ValueError, RecursionError) as exc:  # also a number over 4300 digits, or nesting too deep
        raise InputError(f"take header is not valid JSON: {exc}", path=path, field="header") from None
    if not isinstance(header, dict):
        raise InputError("take header is not a JSON object", path=path, field="header")
    for key in ("fps", "sensor_labels", "record_size", "record_fields"):
        if key not in header:
            raise InputError("take header lacks a required key", path=path, field=key)
    _check_header_types(header, path)
    try:
        dt = _dtype(header["record_fields"])
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad record layout: {exc}", path=path, field="record_fields") from None
    S = len(header["sensor_labels"])
    need = {"tag": (), "seq": (), "t": (), "quat": (S, 4), "acc": (S, 3), "valid": (S,), "crc": ()}
    if header.get("ground_truth") and "gt_pose" in dt.names:
        need.update(gt_pose=(24, 3, 3), gt_trans=(3,))  # found by fuzzing: gt_pose without gt_trans
    for name, shape in need.items():
        if name not in dt.names or dt[name].shape != shape:
            raise InputError(f"record layout lacks {name} {shape}", path=path, field="record_fields")
    if dt.itemsize != header["record_size"] or dt.fields["crc"][1] != dt.itemsize - 4 or dt.fields["tag"][1] != 0:
        raise InputError("record layout does not match record_size", path=path, field="record_size")
    return header, dt, end + 4


_FIELD_TYPE = re.compile(r"[<>|=]?[biuf][1248]")


def _check_header_types(header, path):
    """Types of the header values the reader uses (a CRC-valid header can still hold anything; found
    by fuzzing: "fps": null or "sensor_labels": 5 raised TypeError)."""
    fps = header["fps"]
    if isinstance(fps, bool) or not isinstance(fps, (int, float)):
        raise InputError(f"fps must be a number, not {fps!r}", path=path, field="fps")
    check_fps(fps, path)
    labels = header["sensor_labels"]
    if not isinstance(labels, list) or not labels or not all(isinstance(s, str) for s in labels):
        raise InputError("sensor_labels must be a non-empty list of names", path=path, field="sensor_labels")
    size = header["record_size"]
    if isinstance(size, bool) or not isinstance(size, int):
        raise InputError(f"record_size must be an integer, not {size!r}", path=path, field="record_size")
    fields_ = header["record_fields"]
    if not isinstance(fields_, list) or not all(
            isinstance(f, list) and len(f) == 3 and isinstance(f[0], str) and isinstance(f[1], str)
            and _FIELD_TYPE.fullmatch(f[1]) and isinstance(f[2], list)
            and all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= 1 << 16 for d in f[2])
            for f in fields_):
        # plain numeric fields only: numpy parses other dtype strings itself (found by fuzzing: a comma
        # string made numpy's parser raise SyntaxError)
        raise InputError("record_fields must be a list of [name, numeric dtype, shape]", path=path,
                         field="record_fields")
    for key in ("calibration", "metadata"):
        if header.get(key) is not None and not isinstance(header[key], dict):
            raise InputError(f"{key} must be a JSON object or null", path=path, field=key)


def read_take(path, strict=False):
    """Read a .gtake into numpy. A damaged tail is dropped (take.recovered_bytes); bad records before it
    are dropped and counted (take.damaged_records) or, with strict=True, raise InputError."""
    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read take file: {exc.strerror}", path=path) from None
    header, dt, start = _read_header(buf, path)
    R = dt.itemsize
    n = (len(buf) - start) // R
    raw = np.frombuffer(buf, np.uint8, n * R, start).reshape(n, R)
    crc = np.frombuffer(buf, dt, n, start)["crc"]
    ok = np.fromiter((zlib.crc32(row) for row in raw[:, :-4]), dtype=np.uint32, count=n) == crc
    last_good = int(np.flatnonzero(ok)[-1]) if ok.any() else -1
    recovered = len(buf) - start - (last_good + 1) * R
    bad_inside = np.flatnonzero(~ok[:last_good + 1])
    if strict and (len(bad_inside) or recovered):
        where = int(bad_inside[0]) if len(bad_inside) else last_good + 1
        raise InputError("damaged record (CRC mismatch or truncated)", path=path, field=f"record {where}")
    rec = np.frombuffer(buf, dt, last_good + 1, start)
    tags = rec["tag"]
    good = ok[:last_good + 1]
    is_frame = good & (tags == TAG_FRAME)
    frames = rec[is_frame]
    take = Take(path=path, fps=float(header["fps"]), sensor_labels=list(header["sensor_labels"]),
                timestamps=frames["t"].astype(np.float64), quat=frames["quat"], acc=frames["acc"],
                valid=frames["valid"].astype(bool), calibration=header.get("calibration"),
                metadata=dict(header.get("metadata") or {}), header=header,
                recovered_bytes=int(recovered), damaged_records=len(bad_inside),
                records=last_good + 1, data_offset=start)
    if header.get("ground_truth") and "gt_pose" in dt.names:
        take.gt_pose, take.gt_trans = frames["gt_pose"], frames["gt_trans"]
    if take.calibration is not None:
        take.calibrations.append((0, take.calibration))
    _apply_json_records(take, raw[:last_good + 1], tags, good, np.cumsum(is_frame), path)
    take.complete = bool(np.any(good & (tags == TAG_END)))
    return take


def _apply_json_records(take, raw, tags, good, frames_so_far, path):
    idx = np.flatnonzero(good & (tags == TAG_JSON))
    parts, expect = [], None
    for i in idx:
        r = raw[i]
        kind, (part, nparts), nbytes = (int(np.frombuffer(r, "<u4", 1, 8)[0]),
                                        np.frombuffer(r, "<u2", 2, 12), int(np.frombuffer(r, "<u4", 1, 16)[0]))
        if part == 0:
            parts, expect = [], (kind, int(nparts))
        if expect is None or expect != (kind, int(nparts)) or part != len(parts):
            take.damaged_records += 1  # a piece of a JSON block whose other pieces were lost
            parts, expect = [], None
            continue
        parts.append(bytes(r[_JSON_HEAD:_JSON_HEAD + nbytes]))
        if len(parts) == nparts:
            try:
                obj = json.loads(b"".join(parts).decode("utf-8"))
            except (ValueError, RecursionError):
                raise InputError("JSON record is not valid JSON", path=path, field=f"record {i}") from None
            name = JSON_KINDS.get(kind)
            if name == "calibration":
                take.calibration = obj
                take.calibrations.append((int(frames_so_far[i]), obj))
            elif name == "metadata" and isinstance(obj, dict):
                take.metadata.update(obj)
            parts, expect = [], None


def _bench(frames=216_000, ground_truth=False):
    """`python -m gaip_blender.takefile [frames] [--gt]`: write and read a take, print the timings."""
    import tempfile
    rng = np.random.default_rng(0)
    S = 6
    q = rng.normal(size=(frames, S, 4)).astype(np.float32)
    a = rng.normal(size=(frames, S, 3)).astype(np.float32)
    gt = {}
    if ground_truth:
        gt = dict(gt_pose=np.tile(np.eye(3, dtype=np.float32), (frames, 24, 1, 1)),
                  gt_trans=np.zeros((frames, 3), np.float32))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.gtake"
        t0 = time.perf_counter()
        with TakeWriter(path, 60, [f"s{i}" for i in range(S)], ground_truth=ground_truth) as w:
            w.append_many(np.arange(frames) / 60.0, q, a, **gt)
        t1 = time.perf_counter()
        best = min(_timed(read_take, path) for _ in range(3))
        size = path.stat().st_size
    print(f"{frames} frames ({frames / 60 / 3600:.2f} h at 60 fps), ground truth {ground_truth}: "
          f"{size / 1e6:.1f} MB, write {t1 - t0:.2f} s, read_take best of 3 {best:.3f} s")


def _timed(fn, *args):
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


if __name__ == "__main__":
    import sys
    _bench(int(next((a for a in sys.argv[1:] if a.isdigit()), 216_000)), "--gt" in sys.argv)
