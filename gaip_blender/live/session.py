"""A live capture session: rig + calibration + online engine + take recording, without bpy.

Threads (none of them is Blender's main thread):
- the rig's reader threads and assembler thread (gaip_blender.devices.rig). `_on_frame` runs in
  the assembler thread for every rig frame, in order: it feeds the calibration wizard, appends the
  raw frame to the take file while recording (so a take never depends on the UI being responsive)
  and hands the frame to the engine thread (a deque append, never blocks);
- the engine thread: calibrates each frame, pushes it into `Engine.stream()` (online protocol,
  pose of frame k-5 for frame k) and publishes the newest pose; while recording it also keeps the
  take's online poses.
The main thread only reads: `latest_pose()`, `status()`, `calibration_status()` (cheap, lock-free or
a short lock), and drives record/stop/calibrate.

Latency bookkeeping: a pose carries `t_arrival`, the arrival of the sample that completed the frame
whose push released it (`RigFrame.newest_arrival()`), so `t_applied - t_arrival` is the pipeline
latency without the model's 5-frame look-ahead. The Blender tick reports `note_applied`.
"""
import collections
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..calibration import DEFAULT_HELD, Calibration, Limits
from ..devices.rig import Rig
from ..errors import GaipError, InputError
from ..skeleton import IMU_NAMES
from ..takefile import EXTENSION, TakeWriter
from .wizard import CalibrationWizard

MAX_ENGINE_BACKLOG = 30   # frames (0.5 s): beyond this the live stream restarts at the newest frame


@dataclass
class LivePose:
    frame: int            # rig frame index this pose is for
    pose: np.ndarray      # (24,3,3) float32 SMPL local rotations
    joints: object        # (24,3) float32 root-relative joint positions, or None
    t_arrival: float      # arrival of the sample that completed frame `frame + 5` (which released it)
    t_ready: float        # when the engine returned it (host clock)
    recording: bool       # the frame lies inside the take being recorded
    converted: tuple = None   # (converter, converter(pose)) when LiveSession.pose_converter was set
    engine_s: float = 0.0     # seconds the engine thread spent on it (calibrate, model, conversion)
    trans: object = None      # (3,) root translation (SMPL trans, gaip_blender.root_motion), or None


@dataclass
class Recording:
    """What stop_recording() returns: the take file and its online poses."""
    path: Path
    name: str
    frames: int                  # frames written to the take
    first_frame: int             # rig frame index of the take's first frame (-1: no frame)
    poses: object = None         # (frames,24,3,3) float32 online poses, or None without an engine
    missing_poses: int = 0       # take frames the engine gave no pose for (held from the previous one)
    calibrated: bool = False
    events: list = field(default_factory=list)  # rig events during the take (lost / connected)
    error: str = ""              # the take writer failed (disk full, ...): frames up to it are kept
    trans: object = None         # (frames,3) online root translation, or None without a translation model


class LiveSession:
    def __init__(self, ports, engine=None, sensor_labels=IMU_NAMES, fps=60.0, calibration=None,
                 keep_s=10.0, clock=time.perf_counter, engine_thread=True, **rig_kwargs):
        self.sensor_labels = tuple(sensor_labels)
        self.fps = float(fps)
        self.engine = engine
        self.engine_in_own_thread = bool(engine_thread)
        self.clock = clock
        self.ports = list(ports)
        self.rig = Rig(self.ports, self.sensor_labels, fps=self.fps, keep_s=keep_s, on_frame=self._on_frame,
                       clock=clock, **rig_kwargs)
        self._lock = threading.Lock()          # calibration, wizard and recording state
        self._calibration = None
        self._calibrated_at = None             # rig reconnect counts when calibrated
        self._wizard = None
        self._writer = None
        self._rec = None                       # dict of the take being recorded
        self._failed_take = None               # (writer, rec) of a take the writer stopped (disk full...)
        self.take_error = ""                   # why the last take stopped early ("" while fine)
        self._latest_pose = None
        self._queue = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._engine_thread = None
        self._stream = None
        self._stream_cal = None
        self._stream_first = 0
        # optional callable(pose (24,3,3)) -> anything, run in the engine thread (e.g. the Blender
        # layer's bone quaternions, so the main thread only copies numbers into the armature)
        self.pose_converter = None
        self.floor = False            # keep the feet above the floor in the live translation (next stream)
        self._latest_trans = None     # the last root translation: a restarted stream continues from it
        self.engine_restarts = 0
        self.engine_errors = 0
        self.engine_last_error = ""
        self.frames_seen = 0
        self.applied_latency = collections.deque(maxlen=3600)   # seconds, from note_applied
        self.ready_latency = collections.deque(maxlen=3600)     # seconds, arrival -> pose returned
        self.publish_latency = collections.deque(maxlen=3600)   # seconds, arrival -> rig frame published
        self.engine_seconds = collections.deque(maxlen=3600)    # seconds per push (calibrate + model)
        self.overhead_latency = collections.deque(maxlen=3600)  # applied latency minus the engine's compute
        if calibration is not None:
            self.set_calibration(calibration)

    # -- connection ------------------------------------------------------------------------------
    def start(self):
        self._stop.clear()
        if self.engine is not None and self.engine_in_own_thread:
            self._engine_thread = threading.Thread(target=self._engine_loop, name="gaip-live-engine", daemon=True)
            self._engine_thread.start()
        self.rig.start()
        return self

    def stop(self):
        """Disconnect. A take being recorded is finished first (nothing that arrived is lost)."""
        result = None
        if self.recording or self._failed_take is not None:
            result = self.stop_recording(wait_s=0.3)
        self.rig.stop()
        self._stop.set()
        self._wake.set()
        if self._engine_thread is not None:
            self._engine_thread.join(2.0)
            self._engine_thread = None
        return result

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def connected(self):
        """Some port is open (False once stopped: readers keep their last flag)."""
        return self.rig._thread is not None and any(r.connected for r in self.rig.readers)

    # -- calibration -----------------------------------------------------------------------------
    @property
    def calibration(self):
        return self._calibration

    def set_calibration(self, calibration):
        """Use a Calibration (or its dict). Applies to the live stream at once and to a take being
        recorded from its next frame."""
        if isinstance(calibration, dict):
            calibration = Calibration.from_dict(calibration, self.sensor_labels)
        if tuple(calibration.sensor_labels) != self.sensor_labels:
            raise InputError(f"calibration is for sensors {list(calibration.sensor_labels)}, "
                             f"this rig has {list(self.sensor_labels)}", field="sensor_labels")
        with self._lock:
            self._calibration = calibration
            self._calibrated_at = [r.opens for r in self.rig.readers]
            if self._writer is not None:
                self._writer.update_calibration(calibration.to_dict())

    def begin_calibration(self, countdown_s=3.0, hold_s=3.0, transition_s=3.0, tpose_s=3.0, held=DEFAULT_HELD,
                          hold_alignment="model", limits=Limits()):
        """Start the two-step wizard now; poll calibration_status(). On success the calibration is
        used at once (the previous one stays in force until then, and after a failure)."""
        wiz = CalibrationWizard(self.sensor_labels, countdown_s, hold_s, transition_s, tpose_s, held,
                                hold_alignment, limits)
        with self._lock:
            self._wizard = wiz.start(self.clock())
        return self.calibration_status()

    def cancel_calibration(self):
        with self._lock:
            if self._wizard is not None:
                self._wizard.cancel()

    def calibration_status(self):
        """The wizard's status dict (phase, instruction, remaining_s, problems, ...), plus "valid"."""
        with self._lock:
            wiz = self._wizard
            if wiz is None:
                st = {"phase": "idle", "instruction": "not calibrated" if self._calibration is None else
                      "calibrated", "remaining_s": 0.0, "total_remaining_s": 0.0, "problems": [],
                      "done": False, "failed": False}
            else:
                st = wiz.status(self.clock())
                self._adopt(wiz)
        st["valid"] = self._calibration is not None
        return st

    def _adopt(self, wiz):
        """(lock held) take the wizard's result once."""
        if wiz.result is not None and wiz.result is not getattr(self, "_adopted", None):
            self._adopted = wiz.result
            self._calibration = wiz.result
            self._calibrated_at = [r.opens for r in self.rig.readers]
            if self._writer is not None:
                try:
                    self._writer.update_calibration(wiz.result.to_dict())
                except GaipError as exc:   # the disk failed: the take ends here, kept
                    self._rec["error"] = str(exc)
                    self._stop_failed_take(self._writer, self._rec)

    # -- recording -------------------------------------------------------------------------------
    @property
    def recording(self):
        return self._writer is not None

    def record(self, path, name=None, metadata=None):
        """Start appending every rig frame to a new take file `path` (.gtake). Never overwrites."""
        path = Path(path)
        if path.suffix != EXTENSION:
            path = path.with_suffix(EXTENSION)
        with self._lock:
            if self._writer is not None:
                raise GaipError(f"already recording {self._rec['path']}")
            if self._failed_take is not None:
                raise GaipError(f"the take {self._failed_take[1]['path']} stopped on a write error: "
                                "finish it (Stop) first")
            cal = self._calibration
            meta = {"name": name or path.stem, "source": "live", "ports": [p.path for p in self.ports],
                    "protocols": sorted({p.protocol for p in self.ports})}
            meta.update(metadata or {})
            path.parent.mkdir(parents=True, exist_ok=True)
            writer = TakeWriter(path, self.fps, self.sensor_labels,
                                calibration=None if cal is None else cal.to_dict(), metadata=meta)
            self._rec = {"path": path, "name": meta["name"], "first": -1, "last": -1, "frames": 0, "t0": None,
                         "poses": {}, "trans": {}, "error": "", "events_from": len(self.rig.events), "end": None}
            self._writer = writer
            self.take_error = ""
        return path

    @property
    def recording_failed(self):
        """True when the take writer stopped the take (disk full, folder gone read-only, I/O error):
        the file holds every frame before it; take_failed_recording() returns its Recording."""
        return self._failed_take is not None

    def take_failed_recording(self, wait_s=0.0):
        """The Recording of a take the writer stopped, once (None when there is none)."""
        with self._lock:
            if self._failed_take is None:
                return None
            writer, rec = self._failed_take
            self._failed_take = None
        return self._finish_recording(writer, rec, wait_s)

    def stop_recording(self, wait_s=0.5):
        """Close the take (every frame that arrived is in it) and return a Recording with the online
        poses of its frames; waits up to wait_s for the engine's last 5 (look-ahead) poses."""
        with self._lock:
            writer, rec = self._writer, self._rec
            if writer is None:
                if self._failed_take is None:
                    raise GaipError("not recording")
                writer, rec = self._failed_take
                self._failed_take = None
            self._writer = None
            rec["end"] = rec["last"]
        return self._finish_recording(writer, rec, wait_s)

    def _finish_recording(self, writer, rec, wait_s):
        error = rec["error"]
        try:
            if writer.failed is None:
                writer.add_metadata({"frames": rec["frames"], "first_rig_frame": rec["first"],
                                     "events": [list(e[1:4]) for e in list(self.rig.events)[rec["events_from"]:]]})
        except GaipError as exc:
            error = error or str(exc)
        writer.close()
        poses, missing, trans = None, 0, None
        if self.engine is not None and rec["frames"]:
            end = time.monotonic() + wait_s
            want = range(rec["first"], rec["first"] + rec["frames"])
            while time.monotonic() < end and not all(i in rec["poses"] for i in want):
                time.sleep(0.005)
            poses, missing = self._take_poses(rec, want)
            trans = self._take_trans(rec, want)
        events = [e for e in list(self.rig.events)[rec["events_from"]:]]
        return Recording(rec["path"], rec["name"], rec["frames"], rec["first"], poses, missing,
                         self._calibration is not None, events, error, trans=trans)

    @staticmethod
    def _take_poses(rec, frames):
        got = dict(rec["poses"])
        if not got:
            return None, len(frames)
        first_known = got[min(got)]
        out, missing, prev = [], 0, first_known
        for i in frames:
            if i in got:
                prev = got[i]
            else:
                missing += 1
            out.append(prev)
        return np.stack(out).astype(np.float32), missing

    @staticmethod
    def _take_trans(rec, frames):
        """(frames,3) root translations, a frame without one holding the previous; None if none came."""
        got = dict(rec["trans"])
        if not got:
            return None
        prev, out = got[min(got)], []
        for i in frames:
            prev = got.get(i, prev)
            out.append(prev)
        return np.stack(out).astype(np.float64)

    # -- the assembler thread --------------------------------------------------------------------
    def _on_frame(self, frame):
        self.frames_seen += 1
        arrival = frame.newest_arrival()
        if arrival == arrival:   # not NaN
            self.publish_latency.append(frame.t_emit - arrival)
        with self._lock:
            if self._wizard is not None and self._wizard.active:
                self._wizard.add_frame(frame)
                self._adopt(self._wizard)
            writer, rec, cal = self._writer, self._rec, self._calibration
            if writer is not None and not rec["error"]:
                if rec["t0"] is None:
                    rec["t0"], rec["first"] = frame.t, frame.index
                try:
                    writer.append(frame.t - rec["t0"], frame.quat, frame.acc, frame.valid)
                    rec["frames"] += 1
                    rec["last"] = frame.index
                except (GaipError, OSError) as exc:   # disk full etc.: keep what is written, say so
                    rec["error"] = str(exc) if isinstance(exc, GaipError) else \
                        f"{rec['path']}: cannot write the take: {exc}; recording stopped after {rec['frames']} frames"
                    self._stop_failed_take(writer, rec)
                    writer = None
        if self.engine is None:
            return
        item = (frame, cal, rec if writer is not None else None)
        if not self.engine_in_own_thread:
            self._push_guarded(item)
            return
        self._queue.append(item)
        self._wake.set()

    def _stop_failed_take(self, writer, rec):
        """Under the lock: the writer failed, so the take ends here (no more appends, the file is
        released); the main thread collects its Recording with take_failed_recording()."""
        self._writer = None
        rec["end"] = rec["last"]
        self._failed_take = (writer, rec)
        self.take_error = rec["error"]
        try:
            writer.close()
        except GaipError:
            pass  # the writer already failed; what it wrote stays readable

    # -- the engine thread -----------------------------------------------------------------------
    def _engine_loop(self):
        while not self._stop.is_set():
            self._wake.wait(0.1)
            self._wake.clear()
            q = self._queue
            if len(q) > MAX_ENGINE_BACKLOG:   # the model is slower than real time: catch up, say so
                while len(q) > 1:
                    q.popleft()
                self._stream = None
                self.engine_restarts += 1
            while q:
                self._push_guarded(q.popleft())

    def _push_guarded(self, item):
        try:
            self._push(*item)
        except Exception as exc:      # a bad frame or model error must not end live preview
            self.engine_errors += 1
            self.engine_last_error = f"{type(exc).__name__}: {exc}"
            self._stream = None

    def _push(self, frame, cal, rec):
        if cal is None:
            return
        t0 = time.perf_counter()
        if self._stream is None or cal is not self._stream_cal:
            self._stream = self.engine.stream(floor=self.floor)
            if getattr(self._stream, "tracker", None) is not None and self._latest_trans is not None:
                self._stream.tracker.origin = self._latest_trans   # a restart continues where the root was
            self._stream_cal = cal
            self._stream_first = frame.index
        ori, acc = cal.apply(frame.quat, frame.acc)
        stream = self._stream
        pose = stream.push(ori.astype(np.float32), acc.astype(np.float32), frame.valid)
        if pose is None:
            self.engine_seconds.append(time.perf_counter() - t0)
            return
        idx = self._stream_first + stream.last_frame
        joints = None if stream.last_joints is None else stream.last_joints.copy()
        trans = None if getattr(stream, "last_trans", None) is None else stream.last_trans.copy()
        if trans is not None:
            self._latest_trans = trans
        pose = pose.copy()
        conv, converted = self.pose_converter, None
        if conv is not None:
            try:
                converted = (conv, conv(pose))
            except Exception:            # the main thread converts itself then
                converted = None
        # the pose may belong to a take that was just stopped (its look-ahead poses come later)
        in_take = False
        for r in (rec, self._rec):
            if r is not None and r["first"] >= 0 and idx >= r["first"] and (r["end"] is None or idx <= r["end"]):
                r["poses"][idx] = pose
                if trans is not None:
                    r["trans"][idx] = trans
                in_take = True
        t_ready = self.clock()
        arrival = frame.newest_arrival()
        spent = time.perf_counter() - t0
        self._latest_pose = LivePose(idx, pose, joints, arrival, t_ready, in_take, converted, spent, trans)
        self.engine_seconds.append(spent)
        if np.isfinite(arrival):
            self.ready_latency.append(t_ready - arrival)

    # -- main thread reads -----------------------------------------------------------------------
    def latest_pose(self):
        """The newest LivePose (or None): a plain attribute read, safe from Blender's main thread."""
        return self._latest_pose

    def note_applied(self, pose, t_applied=None):
        """The UI applied `pose` to the armature at t_applied (host clock): record the latency."""
        t = self.clock() if t_applied is None else t_applied
        if pose is not None and np.isfinite(pose.t_arrival):
            self.applied_latency.append(t - pose.t_arrival)
            self.overhead_latency.append(t - pose.t_arrival - pose.engine_s)

    def status(self):
        """{"sensors": [per-sensor dict], "calibration": {...}, "recording": {...}, "engine": {...}}.

        Per sensor: the rig's label, port, connected, state (ok|stale|lost|waiting), rate_hz, age_s,
        drop_pct, samples, reconnects, bad_checksums, garbage_bytes, plus "calibrated" (a
        calibration is in force) and "reconnected_since_calibration" (check it: a re-powered sensor
        may have restarted its fusion with another heading).
        """
        sensors = self.rig.status()
        cal, opens_at = self._calibration, self._calibrated_at
        port_index = {id(r): i for i, r in enumerate(self.rig.readers)}
        for s, row in enumerate(sensors):
            r = self.rig._port_of_slot.get(s)
            row["calibrated"] = cal is not None
            row["reconnected_since_calibration"] = bool(
                cal is not None and r is not None and opens_at is not None and r.opens > opens_at[port_index[id(r)]])
        rec = self._rec if self._writer is not None else None
        lp = self._latest_pose
        return {
            "sensors": sensors,
            "calibration": {"valid": cal is not None, "created": cal.created if cal is not None else "",
                            "wizard": self._wizard.phase if self._wizard is not None else "idle"},
            "recording": None if rec is None else {"path": str(rec["path"]), "name": rec["name"],
                                                   "frames": rec["frames"], "seconds": rec["frames"] / self.fps,
                                                   "error": rec["error"]},
            "engine": {"running": self.engine is not None, "last_frame": None if lp is None else lp.frame,
                       "backlog": len(self._queue), "restarts": self.engine_restarts,
                       "errors": self.engine_errors, "last_error": self.engine_last_error},
            "frames": self.frames_seen,
            "take_error": self.take_error,
        }


def latency_summary(seconds):
    """p50 / p99 / max in ms of a sequence of latencies in seconds (None when empty)."""
    a = np.asarray(list(seconds), dtype=np.float64) * 1e3
    if not len(a):
        return None
    return {"n": int(len(a)), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def wait_until(cond, timeout, step=0.01):
    """Poll cond() until it is true or timeout seconds passed; returns its last value."""
    end = time.monotonic() + timeout
    while True:
        v = cond()
        if v or time.monotonic() >= end:
            return v
        time.sleep(step)
