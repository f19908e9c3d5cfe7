"""The calibration wizard: a clock-driven state machine around calibration.calibrate (docs/references.md#calibration).

  idle -> countdown_hold -> hold -> countdown_tpose -> tpose -> done | failed      (cancel: cancelled)

The UI starts it and polls `status(now)`; rig frames are fed with `add_frame(frame)` from the rig's
assembler thread. A frame belongs to a step when its grid time `frame.t` lies inside the step's
window, so a busy main thread never shifts which samples are used. A step ends when a frame past its
window arrives, or `grace_s` after the window closed if no frame comes (sensors gone): calibrate()
then reports `no_data` for them. The caller serialises the calls (LiveSession holds a lock).
"""
import numpy as np

from ..calibration import DEFAULT_HELD, CalibrationError, Limits, calibrate

IDLE, COUNTDOWN_HOLD, HOLD, COUNTDOWN_TPOSE, TPOSE, DONE, FAILED, CANCELLED = (
    "idle", "countdown_hold", "hold", "countdown_tpose", "tpose", "done", "failed", "cancelled")
ACTIVE = (COUNTDOWN_HOLD, HOLD, COUNTDOWN_TPOSE, TPOSE)
ALIGNMENT_WORDS = {
    "model": "x axis to the performer's left, y up, z forward",
    "flat": "lying face up, x axis to the performer's right, y forward",
}


class CalibrationWizard:
    def __init__(self, sensor_labels, countdown_s=3.0, hold_s=3.0, transition_s=3.0, tpose_s=3.0,
                 held=DEFAULT_HELD, hold_alignment="model", limits=Limits(), grace_s=0.25):
        self.sensor_labels = tuple(sensor_labels)
        self.held = tuple(int(i) for i in held)
        self.hold_alignment = hold_alignment
        self.limits = limits
        self.grace_s = float(grace_s)
        self.lengths = [(COUNTDOWN_HOLD, float(countdown_s)), (HOLD, float(hold_s)),
                        (COUNTDOWN_TPOSE, float(transition_s)), (TPOSE, float(tpose_s))]
        if min(s for _, s in self.lengths[1::2]) <= 0 or min(s for _, s in self.lengths) < 0:
            raise ValueError("hold and T-pose must last > 0 s and countdowns >= 0 s")
        self.phase = IDLE
        self.windows = {}
        self.result = None          # Calibration once done
        self.problems = []          # calibration.Problem list once failed
        self.message = ""
        self._buf = {HOLD: [], TPOSE: []}
        self._last_frame_t = -np.inf

    def start(self, now):
        t = float(now)
        self.windows = {}
        for name, length in self.lengths:
            self.windows[name] = (t, t + length)
            t += length
        self.phase = COUNTDOWN_HOLD
        self.result, self.problems, self.message = None, [], ""
        self._buf = {HOLD: [], TPOSE: []}
        return self

    def cancel(self):
        if self.phase in ACTIVE:
            self.phase = CANCELLED
            self.message = "calibration cancelled"

    @property
    def active(self):
        return self.phase in ACTIVE

    def add_frame(self, frame):
        if not self.active:
            return
        self._last_frame_t = max(self._last_frame_t, frame.t)
        for step in (HOLD, TPOSE):
            t0, t1 = self.windows[step]
            if t0 <= frame.t < t1:
                self._buf[step].append((frame.quat.copy(), frame.acc.copy(), frame.valid.copy()))
        self.advance(None)

    def advance(self, now):
        """Move on to the phase the clock (or the newest frame) says; computes the result at the end."""
        if not self.active:
            return self.phase
        _, end = self.windows[TPOSE]
        done_by_frames = self._last_frame_t >= end
        done_by_clock = now is not None and now >= end + self.grace_s
        if done_by_frames or done_by_clock:
            self._finish()
            return self.phase
        t = self._last_frame_t if now is None else max(now, self._last_frame_t)
        for name, _ in self.lengths:
            if t < self.windows[name][1]:
                self.phase = name
                break
        return self.phase

    def _window_arrays(self, step):
        rows = self._buf[step]
        n = len(self.sensor_labels)
        if not rows:
            return np.zeros((0, n, 4)), np.zeros((0, n, 3)), np.zeros((0, n), bool)
        q, a, v = zip(*rows)
        return np.stack(q), np.stack(a), np.stack(v)

    def _finish(self):
        try:
            self.result = calibrate(self._window_arrays(HOLD), self._window_arrays(TPOSE), held=self.held,
                                    hold_alignment=self.hold_alignment, sensor_labels=self.sensor_labels,
                                    limits=self.limits)
        except CalibrationError as exc:
            self.phase = FAILED
            self.problems = exc.problems
            self.message = str(exc)
            return
        self.phase = DONE
        worst = max((s.get("spread_deg", 0.0) for step in self.result.quality.values() for s in step.values()),
                    default=0.0)
        self.message = f"calibrated: {len(self.sensor_labels)} sensors, largest spread {worst:.1f} deg"

    def instruction(self):
        held = ", ".join(self.sensor_labels[i] for i in self.held)
        align = ALIGNMENT_WORDS.get(self.hold_alignment, "in the configured alignment") \
            if isinstance(self.hold_alignment, str) else "in the configured alignment"
        return {
            IDLE: "not calibrated",
            COUNTDOWN_HOLD: f"get ready: hold the {held} sensor still, {align}",
            HOLD: f"hold the {held} sensor still, {align}",
            COUNTDOWN_TPOSE: "get ready: strap the sensors on and stand in a T-pose",
            TPOSE: "stand still in a T-pose",
        }.get(self.phase, self.message)

    def status(self, now):
        """{"phase", "instruction", "remaining_s" (of the current phase), "total_remaining_s",
        "problems" [messages], "done", "failed"}: what the UI shows."""
        self.advance(now)
        remaining = total = 0.0
        if self.active:
            t0, t1 = self.windows[self.phase]
            remaining = max(0.0, t1 - now)
            total = max(0.0, self.windows[TPOSE][1] - now)
        return {"phase": self.phase, "instruction": self.instruction(), "remaining_s": remaining,
                "total_remaining_s": total, "problems": [p.message for p in self.problems],
                "samples": {step: len(self._buf[step]) for step in (HOLD, TPOSE)},
                "done": self.phase == DONE, "failed": self.phase == FAILED}
