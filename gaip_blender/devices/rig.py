"""The rig: every port's samples assembled into 60 Hz rig frames (policy: docs/live-capture.md).

Frame policy (FrameAssembler, a pure function of the arrival-stamped samples):
- Frames sit on a grid of period P = 1/fps in host time. When the sensors run near the frame rate
  (every live sensor's mean inter-arrival > 0.75 P), the grid is phase-locked to them: after each
  frame the next nominal time is t + P + gain * (completion - t), so it follows the arrivals instead
  of drifting against the sensors' clocks. Faster sensors get the plain grid (exactly fps).
- Frame k is emitted as soon as every *live* sensor (not lost, a sample within `hold_s`) has
  delivered a sample since frame k-1 (and the newest samples of sensors sharing one port lie within
  P/2 of each other, so a frame never takes half of one hub burst and half of the next), but not
  before t_k - 0.9 P (t_k - P/4 for sensors faster than the frame rate, which keeps them at fps;
  sensors at the frame rate cannot complete frames faster than they send, and after a late burst
  the grid runs a slot ahead of them until the loop pulls it back). This adds no waiting to the
  sample that completes the frame. If some live sensor is late it is emitted at the deadline t_k + P/2.
- Per sensor: FRESH = new sample(s) since the previous frame: newest orientation, mean of the new
  accelerations (a box filter when the sensor runs faster than 60 Hz). HELD = no new sample but one
  within `hold_s`: the previous values repeated. MISSING = nothing within `hold_s`, or the port is
  lost: the last values repeated (identity / zero before any). `valid` is True only for FRESH, so a
  take marks everything that was not measured for that frame.
- Decisions use the samples' arrival stamps, not the time the assembler thread happens to run, so
  pressure on other threads changes when a frame is published, never what it contains.

Threads: one PortReader per port appends to an inbox deque (never blocks); one assembler thread
turns the inbox into frames, keeps the newest in `latest_frame()` and the last `keep_s` seconds in a
deque, and calls `on_frame(frame)` (that is where a live session feeds the engine / take writer).
"""
import collections
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..skeleton import IMU_NAMES
from . import protocols
from .reader import PortReader

FRESH, HELD, MISSING = 0, 1, 2
STATE_NAMES = ("fresh", "held", "missing")


@dataclass
class RigFrame:
    index: int
    t: float                # nominal grid time, host clock seconds
    t_emit: float           # host clock when the frame was published
    quat: np.ndarray        # (S,4) raw wxyz, IMU world
    acc: np.ndarray         # (S,3) raw free acceleration, IMU world, m/s^2
    state: np.ndarray       # (S,) int8 FRESH/HELD/MISSING
    arrival: np.ndarray     # (S,) arrival stamp of each sensor's newest sample (nan: none yet)
    t_device: np.ndarray    # (S,) device clock of that sample (nan: protocol has none)
    trigger: str            # "complete" | "deadline"

    @property
    def valid(self):
        return self.state == FRESH

    def newest_arrival(self):
        """Arrival of the newest fresh sample: the start of the arrival -> pose-applied latency."""
        fresh = self.state == FRESH
        return float(self.arrival[fresh].max()) if fresh.any() else float("nan")


class FrameAssembler:
    def __init__(self, n_sensors, fps=60.0, hold_s=0.1, gain=0.1, drop_window=600, groups=None):
        self.n = n_sensors
        # sensors that share a port (a hub sends one instant's samples together); a frame waits until
        # each group's newest samples are from one instant, so it never takes half of two bursts
        self.groups = [np.array(g, int) for g in (groups or []) if len(g) > 1]
        self.period = 1.0 / float(fps)
        self.hold_s = float(hold_s)
        self.gain = float(gain)
        self.quat = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n_sensors, 1))
        self.acc = np.zeros((n_sensors, 3))
        self.arrival = np.full(n_sensors, np.nan)
        self.t_device = np.full(n_sensors, np.nan)
        self.lost = np.zeros(n_sensors, bool)
        self._acc_sum = np.zeros((n_sensors, 3))
        self._acc_n = np.zeros(n_sensors, np.int64)
        self.samples = np.zeros(n_sensors, np.int64)
        self.interval = np.full(n_sensors, np.nan)      # EMA of inter-arrival time
        self.t_next = None
        self._wake_early = None
        self.index = 0
        self.deadline_frames = 0
        self.skipped_slots = 0
        self._recent = np.zeros((drop_window, n_sensors), bool)   # not-fresh flags of recent frames
        self._recent_n = 0

    def add(self, s):
        k = s.sensor
        if self.samples[k] and np.isfinite(self.arrival[k]):
            dt = s.t_arrival - self.arrival[k]
            self.interval[k] = dt if np.isnan(self.interval[k]) else 0.9 * self.interval[k] + 0.1 * dt
        self.quat[k] = s.quat
        self.arrival[k] = s.t_arrival
        self.t_device[k] = s.t_device
        self._acc_sum[k] += s.acc
        self._acc_n[k] += 1
        self.samples[k] += 1
        self.lost[k] = False
        if self.t_next is None:
            self.t_next = s.t_arrival

    def set_lost(self, slots):
        self.lost[list(slots)] = True

    def live(self, now):
        with np.errstate(invalid="ignore"):
            return ~self.lost & (now - self.arrival <= self.hold_s)

    def next_deadline(self):
        """When poll() must run next even if no sample arrives."""
        if self.t_next is None:
            return None
        return self._wake_early if self._wake_early is not None else self.t_next + 0.5 * self.period

    def _coherent(self, live):
        for g in self.groups:
            a = self.arrival[g[live[g]]]
            if len(a) > 1 and a.max() - a.min() >= 0.5 * self.period:
                return False
        return True

    def _slow(self, live):
        """Do all live sensors run near the frame rate (one sample per frame)?"""
        return bool(live.any() and np.all(self.interval[live] > 0.75 * self.period))

    def poll(self, now, t_emit=None):
        frames = []
        self._wake_early = None
        while self.t_next is not None:
            live = self.live(now)
            fresh = self._acc_n > 0
            slow = self._slow(live)
            if live.any() and fresh[live].all() and self._coherent(live):
                earliest = self.t_next - (0.9 if slow else 0.25) * self.period
                if now < earliest:
                    self._wake_early = earliest
                    break
                trigger = "complete"
            elif now >= self.t_next + 0.5 * self.period:
                trigger = "deadline"
            else:
                break
            frames.append(self._emit(now, live, fresh, slow, trigger, now if t_emit is None else t_emit))
        return frames

    def _emit(self, now, live, fresh, slow, trigger, t_emit):
        state = np.where(fresh, FRESH, np.where(live, HELD, MISSING)).astype(np.int8)
        self.acc[fresh] = self._acc_sum[fresh] / self._acc_n[fresh, None]
        frame = RigFrame(self.index, self.t_next, t_emit, self.quat.copy(), self.acc.copy(), state,
                         self.arrival.copy(), self.t_device.copy(), trigger)
        self._acc_sum[:] = 0.0
        self._acc_n[:] = 0
        self._recent[self.index % len(self._recent)] = ~fresh
        self._recent_n = min(self._recent_n + 1, len(self._recent))
        p = self.period
        # Phase-lock only to sensors that run near the frame rate, on the moment the set became complete
        # (the newest fresh arrival, not the emission, which may have waited). With faster sensors every
        # frame has a sample right after t - P/4, which would bias the loop; the plain grid is right there.
        if trigger == "complete" and slow:
            completed = float(self.arrival[fresh & live].max())
            self.t_next += p + self.gain * float(np.clip(completed - self.t_next, -0.5 * p, 0.5 * p))
        else:
            self.t_next += p
        if trigger == "deadline":
            self.deadline_frames += 1
        if now - self.t_next > 1.0:          # asleep for over a second: do not replay it
            missed = int((now - self.t_next) / p)
            self.t_next += missed * p
            self.skipped_slots += missed
        self.index += 1
        return frame

    def drop_fraction(self):
        """(S,) share of the recent frames in which each sensor had no fresh sample."""
        if not self._recent_n:
            return np.zeros(self.n)
        return self._recent[:self._recent_n].mean(axis=0)


@dataclass
class PortSpec:
    """path: device path or pyserial URL. WitMotion: `sensor` = the rig slot of its one sensor.
    GAIP or HiPNUC hub: `sensors` = {hub sensor / node id: rig slot} (default: id i -> slot i)."""
    path: str
    protocol: str
    sensor: int = None
    sensors: dict = field(default=None)
    baudrate: int = None

    def sensor_map(self, n_slots):
        if not protocols.get(self.protocol).hub:
            if self.sensor is None:
                raise ValueError(f"{self.path}: a WitMotion port needs the rig slot of its sensor")
            return {0: int(self.sensor)}
        return dict(self.sensors) if self.sensors is not None else {i: i for i in range(n_slots)}


def specs_for_ports(protocol, paths):
    """PortSpecs for ports in sensor order: WitMotion one port per rig slot, a hub (gaip, hipnuc) one port."""
    if not protocols.get(protocol).hub:
        return [PortSpec(p, protocol, sensor=i) for i, p in enumerate(paths)]
    return [PortSpec(paths[0], protocol)]


class Rig:
    def __init__(self, ports, sensor_labels=IMU_NAMES, fps=60.0, hold_s=0.1, keep_s=10.0, on_frame=None,
                 clock=time.perf_counter, reopen_interval=0.2):
        self.sensor_labels = tuple(sensor_labels)
        self.n = len(self.sensor_labels)
        self.fps = float(fps)
        self.clock = clock
        self.on_frame = on_frame
        self.assembler = FrameAssembler(self.n, fps, hold_s, groups=[sorted(set(spec.sensor_map(self.n).values()))
                                                                     for spec in ports])
        self.frames = collections.deque(maxlen=max(1, int(keep_s * fps)))
        self.events = collections.deque(maxlen=200)     # (clock, kind, port name, slots, message)
        self.callback_errors = 0
        self._latest = None
        self._inbox = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = None
        self.readers = []
        self._slots_of = {}
        for spec in ports:
            smap = spec.sensor_map(self.n)
            bad = [s for s in smap.values() if not 0 <= s < self.n]
            if bad:
                raise ValueError(f"{spec.path}: rig slots {bad} out of range for {self.n} sensors")
            r = PortReader(spec.path, spec.protocol, self._on_samples, smap, spec.baudrate, self._on_event,
                           reopen_interval, clock=clock)
            self.readers.append(r)
            self._slots_of[id(r)] = sorted(set(smap.values()))
        self._port_of_slot = {s: r for r in self.readers for s in self._slots_of[id(r)]}

    # -- reader side (reader threads): append and wake, nothing else
    def _on_samples(self, samples):
        self._inbox.extend(samples)
        self._wake.set()

    def _on_event(self, kind, reader, message):
        slots = self._slots_of[id(reader)]
        self.events.append((self.clock(), kind, reader.name, slots, message))
        if kind == "lost":
            self._inbox.append(("lost", slots))
            self._wake.set()

    # -- assembler thread
    def _run(self):
        asm = self.assembler
        while not self._stop.is_set():
            dl = asm.next_deadline()
            timeout = 0.1 if dl is None else min(0.1, max(0.0, dl - self.clock()))
            self._wake.wait(timeout)
            self._wake.clear()
            frames = []
            inbox = self._inbox
            while inbox:
                item = inbox.popleft()
                if isinstance(item, tuple) and item[0] == "lost":
                    asm.set_lost(item[1])
                    continue
                frames += asm.poll(item.t_arrival, self.clock())
                asm.add(item)
                frames += asm.poll(item.t_arrival, self.clock())
            frames += asm.poll(self.clock())
            for f in frames:
                self.frames.append(f)
                self._latest = f
                if self.on_frame is not None:
                    try:
                        self.on_frame(f)
                    except Exception as exc:   # a consumer's bug must not stop capture
                        self.callback_errors += 1
                        self.events.append((self.clock(), "callback_error", "", [], repr(exc)))

    def start(self):
        self._stop.clear()
        for r in self.readers:
            r.start()
        self._thread = threading.Thread(target=self._run, name="gaip-rig", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._wake.set()
        for r in self.readers:
            r.stop()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- main thread: cheap, lock-free reads
    def latest_frame(self):
        return self._latest

    def status(self):
        """One dict per sensor for a UI: connection, state, rate, age, drops, port counters."""
        asm = self.assembler
        now = self.clock()
        drop = asm.drop_fraction()
        out = []
        for s, label in enumerate(self.sensor_labels):
            r = self._port_of_slot.get(s)
            age = now - asm.arrival[s] if np.isfinite(asm.arrival[s]) else float("inf")
            connected = bool(r is not None and r.connected)
            if not connected:
                state = "lost" if r is not None and r.opens else "waiting"
            elif age > 0.5:
                state = "stale"
            else:
                state = "ok"
            rate = 0.0 if age > 0.5 or not np.isfinite(asm.interval[s]) else 1.0 / max(asm.interval[s], 1e-6)
            st = r.decoder.stats if r is not None else None
            out.append({"label": label, "port": r.name if r else None, "connected": connected, "state": state,
                        "rate_hz": round(rate, 1), "age_s": age, "drop_pct": round(100.0 * float(drop[s]), 1),
                        "samples": int(asm.samples[s]), "reconnects": max(0, (r.opens if r else 0) - 1),
                        "bad_checksums": st.bad_checksum if st else 0,
                        "garbage_bytes": st.garbage_bytes if st else 0})
        return out
