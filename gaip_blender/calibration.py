"""Two-step live calibration (docs/references.md#calibration), its quality check, and applying it to every frame.

Step 1, heading/frame hold: one sensor (or several) is held still for ~3 s with its axes in a known
alignment to the model frame (`hold_alignment` R_MS: "model" = sensor x to the subject's left, y up,
z forward; "flat" = lying face up, x to the subject's right, y forward). Its mean orientation R_IS
gives R_GI = R_MS R_IS^T (IMU world -> model world). Sensors not held use the first held sensor's
R_GI, which is right when all sensors share one IMU world frame (magnetometer-referenced fusion, or
one hub). Sensors with their own heading (e.g. BNO08x game rotation vectors) must all be held
together, aligned, and all be listed in `held`.

Step 2, T-pose for ~3 s: every bone is at rest (R_MB = I), so per sensor R_BS = (R_GI R_IS)^T, and
the mean model-frame free acceleration is the sensor's acceleration offset.

Every frame: R_MB = R_GI R_IS R_BS and a_M = R_GI a_I - offset, with a_I the free acceleration in
the IMU world frame (gaip_blender.devices.sample).

Quality check: a sensor that moves during a hold (orientation spread or acceleration jitter), one
whose gravity is inconsistent with its orientation (a large mean free acceleration at rest), or one
that sent too little data is reported by name with what to do, and calibrate() refuses to return.
"""
from dataclasses import dataclass, field
import datetime

import numpy as np

from .errors import GaipError, InputError
from .rotations import geodesic_angle, orthonormalize, quat_to_matrix
from .skeleton import IMU_NAMES

FORMAT_VERSION = 1
GRAVITY = 9.80665
HOLD_ALIGNMENTS = {
    "model": np.eye(3),
    "flat": np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]),
}
DEFAULT_HELD = (5,)   # the pelvis sensor


@dataclass(frozen=True)
class Limits:
    max_spread_deg: float = 5.0      # 95th percentile of the angle to the mean orientation
    max_acc_jitter: float = 1.5      # m/s^2, norm of the per-axis standard deviation
    max_gravity_residual: float = 1.5  # m/s^2, |mean free acceleration| at rest
    min_valid_fraction: float = 0.5
    min_samples: int = 10


@dataclass
class Problem:
    sensor: str
    step: str      # "hold" | "tpose"
    kind: str      # "no_data" | "moving" | "gravity"
    message: str


class CalibrationError(GaipError):
    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("calibration rejected:\n" + "\n".join(f"- {p.message}" for p in self.problems))


@dataclass
class Calibration:
    sensor_labels: tuple
    R_GI: np.ndarray          # (S,3,3) IMU world -> model world
    R_BS: np.ndarray          # (S,3,3) sensor -> bone
    acc_offset: np.ndarray    # (S,3) m/s^2, model frame
    held: tuple = DEFAULT_HELD
    hold_alignment: np.ndarray = field(default_factory=lambda: np.eye(3))
    quality: dict = field(default_factory=dict)
    created: str = ""

    def apply(self, quat, acc):
        """Raw quat (...,S,4) wxyz and free acc (...,S,3) IMU world -> model-frame bone orientation
        (...,S,3,3) and acceleration (...,S,3)."""
        r_is = quat_to_matrix(quat)
        ori = self.R_GI @ r_is @ self.R_BS
        acc_m = np.einsum("sij,...sj->...si", self.R_GI, np.asarray(acc, dtype=np.float64)) - self.acc_offset
        return ori, acc_m

    def to_dict(self):
        """JSON-ready dict in the take header's calibration shape (docs/take-format.md): "R_GI" is the
        3x3 of the first held sensor; "R_GI_per_sensor" (S,3,3) is added when sensors differ."""
        d = {
            "version": FORMAT_VERSION,
            "method": "hold+tpose",
            "sensor_labels": list(self.sensor_labels),
            "R_GI": self.R_GI[self.held[0]].tolist(),
            "R_BS": self.R_BS.tolist(),
            "acc_offset": self.acc_offset.tolist(),
            "held": [int(i) for i in self.held],
            "hold_alignment": np.asarray(self.hold_alignment).tolist(),
            "quality": self.quality,
            "created": self.created,
        }
        if np.abs(self.R_GI - self.R_GI[self.held[0]]).max() > 1e-12:
            d["R_GI_per_sensor"] = self.R_GI.tolist()
        return d

    @classmethod
    def from_dict(cls, d, sensor_labels=None, path=None):
        """Inverse of to_dict. Also reads the take format's minimal form (method, R_GI 3x3, R_BS, acc_offset),
        e.g. takefile.identity_calibration; then sensor_labels names the sensors."""
        if not isinstance(d, dict):
            raise InputError("calibration is not a mapping", path=path)
        if d.get("version", FORMAT_VERSION) != FORMAT_VERSION:
            raise InputError(f"unsupported calibration version {d.get('version')!r}", path=path, field="version")

        def arr(key, shapes):
            try:
                a = np.asarray(d[key], dtype=np.float64)
            except KeyError:
                raise InputError("calibration lacks this field", path=path, field=key) from None
            except (TypeError, ValueError):
                raise InputError("calibration field is not numeric", path=path, field=key) from None
            if not any(len(a.shape) == len(sh) and all(x is None or x == y for x, y in zip(sh, a.shape))
                       for sh in shapes) or not np.all(np.isfinite(a)):
                raise InputError(f"expected finite numbers of shape {' or '.join(map(str, shapes))}, got {a.shape}",
                                 path=path, field=key)
            return a

        r_bs = arr("R_BS", [(None, 3, 3)])   # None: any length
        n = r_bs.shape[0]
        labels = tuple(d.get("sensor_labels") or sensor_labels or ())
        if len(labels) != n:
            raise InputError(f"{n} mounting rotations for {len(labels)} sensor labels", path=path, field="sensor_labels")
        if "R_GI_per_sensor" in d:
            r_gi = arr("R_GI_per_sensor", [(n, 3, 3)])
        else:
            r_gi = arr("R_GI", [(3, 3), (n, 3, 3)])
            r_gi = np.broadcast_to(r_gi, (n, 3, 3)).copy()
        held = tuple(int(i) for i in d.get("held", DEFAULT_HELD if n > max(DEFAULT_HELD) else (0,)))
        align = arr("hold_alignment", [(3, 3)]) if "hold_alignment" in d else np.eye(3)
        cal = cls(labels, r_gi, r_bs, arr("acc_offset", [(n, 3)]), held, align,
                  dict(d.get("quality") or {}), str(d.get("created", "")))
        for key in ("R_GI", "R_BS"):
            m = getattr(cal, key)
            if np.abs(m @ np.swapaxes(m, -1, -2) - np.eye(3)).max() > 1e-4 or np.any(np.linalg.det(m) < 0):
                raise InputError("not rotation matrices", path=path, field=key)
        return cal


def _window(quat, acc, valid):
    quat = np.asarray(quat, dtype=np.float64)
    acc = np.asarray(acc, dtype=np.float64)
    if quat.ndim != 3 or quat.shape[-1] != 4 or acc.shape != quat.shape[:2] + (3,):
        raise ValueError(f"expected quat (N,S,4) and acc (N,S,3), got {quat.shape} and {acc.shape}")
    valid = np.ones(quat.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    valid = valid & np.all(np.isfinite(quat), -1) & np.all(np.isfinite(acc), -1)
    return quat, acc, valid


def _still_sensor(quat, acc, valid, s, label, step, limits, problems):
    """Mean orientation (3,3) and mean free acceleration of sensor s over a hold, or None + problems."""
    what = {"hold": "the heading hold", "tpose": "the T-pose"}[step]
    n_total = quat.shape[0]
    ok = valid[:, s]
    n = int(ok.sum())
    if n < max(limits.min_samples, limits.min_valid_fraction * n_total):
        problems.append(Problem(label, step, "no_data",
                                f"sensor '{label}': no data during {what} ({n} of {n_total} frames); check that it "
                                "is connected and powered (the panel shows it as lost or stale), then retry"))
        return None
    r = quat_to_matrix(quat[ok, s])
    mean_r = orthonormalize(r.mean(axis=0))
    spread = float(np.percentile(np.degrees(geodesic_angle(mean_r[None], r)), 95))
    a = acc[ok, s]
    jitter = float(np.linalg.norm(a.std(axis=0)))
    mean_a = a.mean(axis=0)
    stats = {"spread_deg": round(spread, 3), "acc_jitter": round(jitter, 4),
             "gravity_residual": round(float(np.linalg.norm(mean_a)), 4), "samples": n}
    bad = False
    if spread > limits.max_spread_deg or jitter > limits.max_acc_jitter:
        problems.append(Problem(label, step, "moving",
                                f"sensor '{label}' moved during {what} (orientation spread {spread:.1f} deg, "
                                f"acceleration jitter {jitter:.2f} m/s^2): keep it still for the whole countdown "
                                "and retry"))
        bad = True
    if np.linalg.norm(mean_a) > limits.max_gravity_residual:
        g = mean_a + np.array([0.0, 0.0, GRAVITY])
        mag = float(np.linalg.norm(g))
        tilt = float(np.degrees(np.arccos(np.clip(g[2] / max(mag, 1e-9), -1, 1))))
        if abs(mag - GRAVITY) > 1.0:
            why = (f"it reads gravity as {mag:.1f} m/s^2 instead of {GRAVITY:.1f}: its accelerometer range or units "
                   "do not match the protocol (WitMotion: set the range to 16 g)")
        else:
            why = (f"its gravity is {tilt:.0f} deg away from the vertical of its own orientation: the orientation "
                   "is not fused with this accelerometer or its axes are remapped; reset the sensor's orientation "
                   "(or fix the axis mapping in its firmware)")
        problems.append(Problem(label, step, "gravity",
                                f"sensor '{label}': gravity is inconsistent during {what} — {why}, then recalibrate"))
        bad = True
    return (None if bad else (mean_r, mean_a)), stats


def _still(quat, acc, valid, s, label, step, limits, problems):
    res = _still_sensor(quat, acc, valid, s, label, step, limits, problems)
    return (None, {}) if res is None else res


def frame_from_hold(quat, acc, valid=None, held=DEFAULT_HELD, hold_alignment="model",
                    sensor_labels=IMU_NAMES, limits=Limits()):
    """Step 1 -> (R_GI (S,3,3), quality {label: stats}, problems)."""
    quat, acc, valid = _window(quat, acc, valid)
    r_ms = _alignment(hold_alignment)
    n_s = quat.shape[1]
    held = tuple(int(i) for i in held)
    if not held or any(not 0 <= i < n_s for i in held):
        raise ValueError(f"held sensors {held} out of range for {n_s} sensors")
    problems, quality, r_gi = [], {}, {}
    for s in held:
        mean, stats = _still(quat, acc, valid, s, sensor_labels[s], "hold", limits, problems)
        quality[sensor_labels[s]] = stats
        if mean is not None:
            r_gi[s] = orthonormalize(r_ms @ mean[0].T)
    out = np.stack([r_gi.get(s, r_gi.get(held[0], np.eye(3))) for s in range(n_s)])
    return out, quality, problems


def mounting_from_tpose(quat, acc, valid, r_gi, sensor_labels=IMU_NAMES, limits=Limits()):
    """Step 2 -> (R_BS (S,3,3), acc_offset (S,3) model frame, quality, problems)."""
    quat, acc, valid = _window(quat, acc, valid)
    problems, quality = [], {}
    r_bs = np.tile(np.eye(3), (quat.shape[1], 1, 1))
    offset = np.zeros((quat.shape[1], 3))
    for s in range(quat.shape[1]):
        mean, stats = _still(quat, acc, valid, s, sensor_labels[s], "tpose", limits, problems)
        quality[sensor_labels[s]] = stats
        if mean is not None:
            r_bs[s] = orthonormalize((r_gi[s] @ mean[0]).T)
            offset[s] = r_gi[s] @ mean[1]
    return r_bs, offset, quality, problems


def calibrate(hold, tpose, held=DEFAULT_HELD, hold_alignment="model", sensor_labels=IMU_NAMES, limits=Limits()):
    """hold, tpose: (quat (N,S,4), acc (N,S,3), valid (N,S) or None) windows of raw samples.

    Returns a Calibration or raises CalibrationError listing every problem found in both steps.
    """
    sensor_labels = tuple(sensor_labels)
    r_gi, q_hold, problems = frame_from_hold(*hold, held=held, hold_alignment=hold_alignment,
                                             sensor_labels=sensor_labels, limits=limits)
    r_bs, offset, q_tpose, p2 = mounting_from_tpose(*tpose, r_gi, sensor_labels=sensor_labels, limits=limits)
    problems += p2
    if problems:
        raise CalibrationError(problems)
    return Calibration(sensor_labels, r_gi, r_bs, offset, tuple(int(i) for i in held), _alignment(hold_alignment),
                       {"hold": q_hold, "tpose": q_tpose},
                       datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))


def _alignment(a):
    if isinstance(a, str):
        try:
            return HOLD_ALIGNMENTS[a].copy()
        except KeyError:
            raise ValueError(f"unknown hold alignment {a!r}; use one of {sorted(HOLD_ALIGNMENTS)}") from None
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (3, 3) or abs(np.linalg.det(a) - 1) > 1e-6:
        raise ValueError("hold alignment must be a rotation matrix")
    return a
