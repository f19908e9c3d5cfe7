"""Invalid-sample policy: what the engine does with samples it must not feed to the model.

A sensor sample (orientation + free acceleration of one sensor in one frame) is invalid when
  - any of its numbers is NaN or infinite,
  - the recording's validity mask marks it invalid (dropped packet, sensor off),
  - its acceleration exceeds ACC_LIMIT (16 g, the range of common IMUs: a larger value is a glitch),
  - its orientation is not a rotation: |R^T R - I| > ROT_TOL anywhere, or det(R) < 0,
  - the file stores it as a quaternion whose norm is zero or off 1 by more than QUAT_TOL (importers
    check this with sample_problems before the quaternion is normalised into a matrix, which would
    turn a zero quaternion into the identity).
Rule: an invalid sample is replaced by the same sensor's last valid sample ("hold"); invalid samples
before a sensor's first valid one take that first valid sample (offline only). Every replaced sample
is flagged in `filled` (T,6). A sensor with no valid sample at all is an InputError: there is nothing
to hold and the model would be fed invented data.
Live streams (SampleHolder) hold the last valid sample and cannot look ahead, so a stream starts only
once each sensor has delivered one valid sample. Offline and live give the same input after that.
"""
import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .skeleton import IMU_NAMES

ACC_LIMIT = 16 * 9.80665  # m/s^2
ROT_TOL = 0.05
QUAT_TOL = 0.05
_EYE = np.eye(3)


def _frame_mask(ori, acc):
    """One frame (the live path), (6,) bool, on Python floats: numpy's per-call cost is most of the work
    on six 3x3 matrices. A sum of a sample's twelve numbers is finite only when each of them is (a sum
    that overflows means numbers that fail the other tests anyway)."""
    bad = []
    for r, (x, y, z) in zip(np.asarray(ori, np.float64).reshape(6, 9).tolist(), np.asarray(acc, np.float64).tolist()):
        a0, a1, a2, a3, a4, a5, a6, a7, a8 = r
        if not math.isfinite(a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7 + a8 + x + y + z):
            bad.append(True)
            continue
        dev = max(abs(a0 * a0 + a3 * a3 + a6 * a6 - 1.0), abs(a1 * a1 + a4 * a4 + a7 * a7 - 1.0),
                  abs(a2 * a2 + a5 * a5 + a8 * a8 - 1.0), abs(a0 * a1 + a3 * a4 + a6 * a7),
                  abs(a0 * a2 + a3 * a5 + a6 * a8), abs(a1 * a2 + a4 * a5 + a7 * a8))
        det = a0 * (a4 * a8 - a5 * a7) - a1 * (a3 * a8 - a5 * a6) + a2 * (a3 * a7 - a4 * a6)
        bad.append(x * x + y * y + z * z > ACC_LIMIT ** 2 or dev > ROT_TOL or det < 0)
    return np.array(bad)


def _take_mask(ori, acc):
    """A take, (..., 6) bool. numpy's stacked 3x3 matmul and LAPACK det go one matrix at a time; the
    Gram entries and the determinant written out over the 9 entries as rows of one (9, N) array run
    over the whole take at once (~5x faster than strided einsums)."""
    f = np.ascontiguousarray(ori.reshape(-1, 9).T)      # f[3 r + c] = R[r][c]
    a = np.ascontiguousarray(acc.reshape(-1, 3).T)
    bad = ~(np.isfinite(f).all(axis=0) & np.isfinite(a).all(axis=0))
    bad |= a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > ACC_LIMIT ** 2
    dev = np.zeros(f.shape[1], f.dtype)
    for i in range(3):
        for j in range(i, 3):
            gram = f[i] * f[j] + f[3 + i] * f[3 + j] + f[6 + i] * f[6 + j]   # column i . column j
            if i == j:
                gram -= 1.0
            np.maximum(dev, np.abs(gram), out=dev)
    det = (f[0] * (f[4] * f[8] - f[5] * f[7]) - f[1] * (f[3] * f[8] - f[5] * f[6])
           + f[2] * (f[3] * f[7] - f[4] * f[6]))
    return (bad | (dev > ROT_TOL) | (det < 0)).reshape(ori.shape[:-2])


def invalid_mask(ori, acc, valid=None):
    """(..., 6) bool: True where a sample must not reach the model. ori (...,6,3,3), acc (...,6,3)."""
    ori = np.asarray(ori)
    acc = np.asarray(acc)
    # NaN compares False everywhere, so the finiteness test alone catches it
    with np.errstate(invalid="ignore", over="ignore"):
        bad = _frame_mask(ori, acc) if ori.shape == (6, 3, 3) else _take_mask(ori, acc)
    if valid is not None:
        bad |= ~np.asarray(valid, dtype=bool)
    return bad


def sample_problems(acc, ori=None, quat=None):
    """Why recorded samples are invalid: {reason: (T,6) bool}, the rule above as an importer applies
    it to what a file holds. acc (T,6,3); ori (T,6,3,3) and quat (T,6,4) wxyz when the file has them."""
    acc = np.asarray(acc, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(acc).all(axis=-1)
        out = {"acceleration over 16 g": np.einsum("...i,...i->...", acc, acc) > ACC_LIMIT ** 2}
        if quat is not None:
            quat = np.asarray(quat, dtype=np.float64)
            finite &= np.isfinite(quat).all(axis=-1)
            norm = np.sqrt(np.einsum("...i,...i->...", quat, quat))
            out["zero quaternion"] = norm < 1e-6
            out["non-unit quaternion"] = (np.abs(norm - 1.0) > QUAT_TOL) & ~out["zero quaternion"]
        if ori is not None:
            ori = np.asarray(ori)
            ori_finite = np.isfinite(ori).all(axis=(-1, -2))
            finite &= ori_finite
            out["not a rotation"] = ori_finite & _take_mask(ori, np.zeros(ori.shape[:-1]))
    out["not finite"] = ~finite
    return out


@dataclass
class FillResult:
    ori: np.ndarray  # (T,6,3,3) `dtype` (float64 unless asked), only valid samples
    acc: np.ndarray  # (T,6,3)
    filled: np.ndarray  # (T,6) bool: True where the sample was replaced


def fill_invalid(ori, acc, valid=None, source=None, dtype=np.float64):
    """Apply the hold rule to a whole take. Raises InputError naming the sensor that never is valid.
    The checks run in the input's own precision (float32 is ample for ROT_TOL and ACC_LIMIT); the
    result is `dtype` (the engine asks for float32, the model's, and saves a conversion)."""
    ori = np.asarray(ori)
    acc = np.asarray(acc)
    if ori.dtype not in (np.float32, np.float64):
        ori = ori.astype(np.float64)
    if acc.dtype not in (np.float32, np.float64):
        acc = acc.astype(np.float64)
    if ori.ndim != 4 or ori.shape[1:] != (6, 3, 3) or acc.shape != ori.shape[:2] + (3,):
        raise InputError(f"expected ori (T,6,3,3) and acc (T,6,3), got {ori.shape} and {acc.shape}",
                         path=source)
    bad = invalid_mask(ori, acc, valid)
    num = ori.shape[0]
    if num == 0:
        raise InputError("the take has no frames", path=source)
    for s in range(6):
        if bad[:, s].all():
            raise InputError(f"sensor slot {s} ({IMU_NAMES[s]}) has no valid sample in {num} frames",
                             path=source, field=IMU_NAMES[s])
    if not bad.any():
        return FillResult(ori.astype(dtype), acc.astype(dtype), bad)
    frames = np.arange(num)[:, None]
    last = np.maximum.accumulate(np.where(bad, -1, frames), axis=0)  # last valid index <= t, or -1
    first = np.argmax(~bad, axis=0)  # first valid index per sensor
    idx = np.where(last < 0, first[None, :], last)
    out_ori, out_acc = ori.astype(dtype), acc.astype(dtype)
    rows, cols = np.nonzero(bad)                 # only the held samples move (usually a few)
    out_ori[rows, cols] = ori[idx[rows, cols], cols]
    out_acc[rows, cols] = acc[idx[rows, cols], cols]
    return FillResult(out_ori, out_acc, bad)


class SampleHolder:
    """Live version of the hold rule, one frame at a time, without allocation per frame."""

    def __init__(self):
        self.ori = np.tile(np.eye(3), (6, 1, 1))
        self.acc = np.zeros((6, 3))
        self.seen = np.zeros(6, dtype=bool)
        self.filled = np.zeros(6, dtype=bool)

    @property
    def ready(self):
        return bool(self.seen.all())

    def apply(self, ori_t, acc_t, valid_t=None):
        """Update with one frame; returns (ori (6,3,3), acc (6,3)) views holding only valid samples.

        `self.filled` flags the sensors that were held this frame. Before `ready` the returned data
        still holds identity/zero for unseen sensors and must not be fed to the model.
        """
        bad = invalid_mask(ori_t, acc_t, valid_t)
        if not bad.any():   # the usual frame: a plain copy
            self.ori[:] = ori_t
            self.acc[:] = acc_t
            self.seen[:] = True
            self.filled[:] = False
            return self.ori, self.acc
        good = ~bad
        self.ori[good] = np.asarray(ori_t)[good]
        self.acc[good] = np.asarray(acc_t)[good]
        self.seen |= good
        self.filled[:] = bad
        return self.ori, self.acc
