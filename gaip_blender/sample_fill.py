"""Invalid-sample policy: what the engine does with samples it must not feed to the model.

A sensor sample (orientation + free acceleration of one sensor in one frame) is invalid when
  - any of its numbers is NaN or infinite,
  - the recording's validity mask marks it invalid (dropped packet, sensor off),
  - its acceleration exceeds ACC_LIMIT (16 g, the range of common IMUs: a larger value is a glitch),
  - its orientation is not a rotation: |R^T R - I| > ROT_TOL anywhere, or det(R) < 0.
Rule: an invalid sample is replaced by the same sensor's last valid sample ("hold"); invalid samples
before a sensor's first valid one take that first valid sample (offline only). Every replaced sample
is flagged in `filled` (T,6). A sensor with no valid sample at all is an InputError: there is nothing
to hold and the model would be fed invented data.
Live streams (SampleHolder) hold the last valid sample and cannot look ahead, so a stream starts only
once each sensor has delivered one valid sample. Offline and live give the same input after that.
"""
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .skeleton import IMU_NAMES

ACC_LIMIT = 16 * 9.80665  # m/s^2
ROT_TOL = 0.05
_EYE = np.eye(3)


def _not_rotation(ori):
    """(...,) bool: |R^T R - I| > ROT_TOL anywhere, or det(R) < 0."""
    if ori.size <= 6 * 9:  # one frame (the live path): two numpy calls are cheapest
        dev = np.swapaxes(ori, -1, -2) @ ori
        dev -= _EYE
        return (np.abs(dev).max(axis=(-1, -2)) > ROT_TOL) | (np.linalg.det(ori) < 0)
    # a take: numpy's stacked 3x3 matmul and LAPACK det go one matrix at a time (~2 us each); the
    # same sums written out run over the whole array at once (~3x faster)
    cols = [ori[..., :, k] for k in range(3)]
    dev = np.zeros(ori.shape[:-2])
    for i in range(3):
        for j in range(i, 3):
            gram = np.einsum("...k,...k->...", cols[i], cols[j])
            np.maximum(dev, np.abs(gram - 1.0 if i == j else gram), out=dev)
    det = np.einsum("...k,...k->...", ori[..., 0, :], np.cross(ori[..., 1, :], ori[..., 2, :]))
    return (dev > ROT_TOL) | (det < 0)


def invalid_mask(ori, acc, valid=None):
    """(..., 6) bool: True where a sample must not reach the model. ori (...,6,3,3), acc (...,6,3)."""
    ori = np.asarray(ori)
    acc = np.asarray(acc)
    with np.errstate(invalid="ignore", over="ignore"):
        # NaN compares False everywhere below, so the finiteness test alone catches it
        bad = ~(np.isfinite(ori).all(axis=(-1, -2)) & np.isfinite(acc).all(axis=-1))
        bad |= np.einsum("...i,...i->...", acc, acc) > ACC_LIMIT ** 2
        bad |= _not_rotation(ori)
    if valid is not None:
        bad |= ~np.asarray(valid, dtype=bool)
    return bad


@dataclass
class FillResult:
    ori: np.ndarray  # (T,6,3,3) float64, only valid samples
    acc: np.ndarray  # (T,6,3)
    filled: np.ndarray  # (T,6) bool: True where the sample was replaced


def fill_invalid(ori, acc, valid=None, source=None):
    """Apply the hold rule to a whole take. Raises InputError naming the sensor that never is valid."""
    ori = np.asarray(ori, dtype=np.float64)
    acc = np.asarray(acc, dtype=np.float64)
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
        return FillResult(ori.copy(), acc.copy(), bad)
    frames = np.arange(num)[:, None]
    last = np.maximum.accumulate(np.where(bad, -1, frames), axis=0)  # last valid index <= t, or -1
    first = np.argmax(~bad, axis=0)  # first valid index per sensor
    idx = np.where(last < 0, first[None, :], last)
    cols = np.arange(6)[None, :]
    return FillResult(ori[idx, cols], acc[idx, cols], bad)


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
        good = ~bad
        self.ori[good] = np.asarray(ori_t)[good]
        self.acc[good] = np.asarray(acc_t)[good]
        self.seen |= good
        self.filled[:] = bad
        return self.ori, self.acc
