"""Output smoothing: a short Gaussian over time on the pose and joints the engine hands out.

Most of the estimate's jitter is frame-to-frame noise: sensor noise passed through the network, and
online the disagreement between consecutive windows. It sits high in the spectrum (10-30 Hz at 60 fps),
where body motion has little power, and the jitter metric (third differences) weighs exactly that band.
A Gaussian of `sigma` frames removes it (docs/results.md, "Output smoothing"). The taps reach
r = min(ceil(3 sigma), FUTURE) frames to each side; sigma 0 turns smoothing off.

- Offline (a whole take): centred on frame t, zero phase. Past the take's ends the frames are odd
  reflections through the first and the last frame, so the ends neither lag nor lead (leaving the
  outside taps out would pull the first frame towards the next ones and the last towards the ones
  before, and a planted foot with them).
- Online: frame t is handed out when frame t + FUTURE arrives. Its past taps t - r .. t - 1 are the
  outputs already handed out (before smoothing), its own tap is what frame t would be handed out as
  (the online blend's, or index PAST alone), and its future taps t + 1 .. t + r come from the newest
  window, the one read at t, which holds those frames at indices PAST + 1 .. PAST + r with fewer frames
  after them. This costs no graph call and no latency. At a take's start, missing past taps are
  renormalised away.

Rotations are averaged as matrices and brought back to rotations by Gram-Schmidt, as the online blend
does. Joint positions are averaged as they are.
"""
import math
from functools import lru_cache

import numpy as np

from . import online_protocol as op
from .online_blend import finish, flat_layout, unflatten
from .rotations import columns_to_rotation

DEFAULT_SIGMA = 1.5  # frames at the model's rate (25 ms at 60 fps), chosen on validation


def check_sigma(sigma):
    sigma = float(sigma)
    if not math.isfinite(sigma) or sigma < 0:
        raise ValueError(f"smoothing sigma must be a number of frames >= 0, not {sigma!r}")
    return sigma


def taps(sigma):
    """(r, weights (2r + 1,)) for offsets -r .. r, unnormalised; sigma 0 gives (0, [1])."""
    sigma = check_sigma(sigma)
    if sigma == 0:
        return 0, np.ones(1)
    r = min(int(math.ceil(3 * sigma)), op.FUTURE)
    k = np.arange(-r, r + 1, dtype=np.float64)
    return r, np.exp(-0.5 * (k / sigma) ** 2)


BLOCK = 2048  # frames per step of smooth_take: its temporaries stay in the CPU's cache


def _reflected(src, a, b, dtype=np.float32):
    """src[a:b] for a range that may stick out of the take: frames before the first and after the last
    are odd reflections through them (2 x[0] - x[-i], 2 x[T-1] - x[2(T-1) - i]), so a linear trend
    continues and the smoothed ends neither lag nor lead."""
    num = len(src)
    idx = np.arange(a, b)
    inside = np.clip(idx, 0, num - 1)
    mirror = np.clip(np.where(idx < 0, -idx, np.where(idx >= num, 2 * (num - 1) - idx, idx)), 0, num - 1)
    seg = np.asarray(src[mirror], dtype)
    out = idx != inside
    if out.any():
        seg[out] = 2 * np.asarray(src[inside[out]], dtype) - seg[out]
    return seg


@lru_cache(maxsize=16)
def _smoothing_matrix(num, sigma):
    """(num, num) float64: smooth_along_time's map on num frames, the blocks applied to the identity."""
    r, w = taps(sigma)
    k = np.zeros((num, num))
    for lo, hi, total in _smoothed_blocks(np.eye(num), r, w / w.sum()):
        k[lo:hi] = total
    return k


def smooth_take(values, sigma, rotations=("pose",), dtype=np.float32):
    """Offline: name -> (T, ...) arrays (None is passed through) -> the same, smoothed, centred; past a
    take's ends the frames are odd reflections (_reflected). A rotation's Gram-Schmidt reads only its
    first two columns, so only those are averaged."""
    r, w = taps(sigma)
    w32 = (w / w.sum()).astype(np.float32)
    out = {}
    for name, x in values.items():
        if x is None or r == 0:
            out[name] = x
            continue
        x = np.asarray(x)
        if name not in rotations:
            out[name] = smooth_along_time(x, sigma, dtype)
            continue
        src = np.ascontiguousarray(np.swapaxes(x[..., :2], -1, -2), np.float32)  # (..., 2, 3) columns as rows
        res = np.empty(x.shape, dtype)
        for lo, hi, total in _smoothed_blocks(src, r, w32):
            res[lo:hi] = columns_to_rotation(total[..., 0, :], total[..., 1, :])
        out[name] = res
    return out


def _smoothed_blocks(src, r, w32):
    """(lo, hi, src[lo:hi] smoothed by the normalised taps w32 of radius r) over blocks of BLOCK frames, in
    the taps' dtype."""
    num = len(src)
    for lo in range(0, num, BLOCK):
        hi = min(num, lo + BLOCK)
        seg = _reflected(src, lo - r, hi + r, w32.dtype)
        total = w32[0] * seg[:hi - lo]
        for i in range(1, 2 * r + 1):
            total += w32[i] * seg[i:i + hi - lo]
        yield lo, hi, total


SHORT = 64  # frames up to which smooth_along_time is one matrix product (a live window, not a take)


def smooth_along_time(x, sigma, dtype=np.float32):
    """(T, ...) values that are not rotations -> `dtype`, smoothed along the first axis as smooth_take
    smooths them (the same taps, odd reflections past either end, so a linear trend passes unchanged). Up
    to SHORT frames the same linear map is one (T, T) matrix product, a tenth of the array steps."""
    x = np.asarray(x)
    r, w = taps(sigma)
    if r == 0 or not len(x):
        return x.astype(dtype)
    if len(x) <= SHORT:
        return (_smoothing_matrix(len(x), float(sigma)) @ x.reshape(len(x), -1)).reshape(x.shape).astype(dtype)
    res = np.empty(x.shape, dtype)
    for lo, hi, total in _smoothed_blocks(x, r, (w / w.sum()).astype(dtype)):
        res[lo:hi] = total
    return res


class TakeSmooth:
    """Online over a whole take: add(start, name -> (n, WINDOW, ...)) for the windows read at frames
    start .. start + n - 1 (their future taps are summed at once), then result(name -> (T, ...) handed-out
    outputs)."""

    def __init__(self, num, sigma, rotations=("pose",)):
        self.num, self.rotations = int(num), rotations
        self.r, self.w = taps(sigma)
        self.ahead = {}

    def add(self, start, windows):
        for name, x in windows.items():
            if x is None or self.r == 0:
                continue
            n = x.shape[0]
            ahead = self.ahead.setdefault(name, np.zeros((self.num,) + x.shape[2:], np.float64))
            rows = x[:, op.OUTPUT_INDEX + 1:op.OUTPUT_INDEX + 1 + self.r]             # (n, r, ...)
            ahead[start:start + n] += np.tensordot(self.w[self.r + 1:], rows, axes=([0], [1]))

    def result(self, handed, dtype=np.float32):
        if self.r == 0:
            return dict(handed)
        r, w = self.r, self.w
        future = w[r + 1:].sum()
        out = {}
        for name, x in handed.items():
            if x is None:
                out[name] = x
                continue
            x = np.asarray(x, dtype=np.float64)
            total = self.ahead[name].copy()
            weight = np.full(self.num, future)
            for i, k in enumerate(range(-r, 1)):       # past taps and the frame's own
                lo = -k
                if lo < self.num:
                    total[lo:] += w[i] * x[:self.num - lo]
                    weight[lo:] += w[i]
            out[name] = finish(name, total / weight.reshape((self.num,) + (1,) * (x.ndim - 1)),
                               self.rotations, dtype)
        return out


class StreamSmooth:
    """Live: push(frame, name -> (...) what frame would be handed out as, name -> (WINDOW, ...) the window
    read at frame) -> name -> smoothed (...). Frames in order from 0. Every output lives side by side in
    one flat row (as in online_blend.StreamBlend); the last r handed-out rows are kept in a ring."""

    def __init__(self, sigma, rotations=("pose",)):
        self.rotations = rotations
        self.r, self.w = taps(sigma)
        self.reset()

    def reset(self):
        self.layout = None  # [(name, shape, offset, size)] fixed by the first push
        self.ring = None    # (r, width): handed-out row of frame f at slot f % r

    def push(self, frame, handed, window, dtype=np.float32):
        r, w = self.r, self.w
        if r == 0:
            return dict(handed)
        if self.layout is None:
            self.layout, width = flat_layout({name: np.shape(x) for name, x in handed.items() if x is not None})
            self.ring = np.zeros((r, width))
            self.future = np.zeros((r, width))
        row = np.empty(self.ring.shape[1])
        for name, shape, at, size in self.layout:
            row[at:at + size] = np.reshape(handed[name], size)
            self.future[:, at:at + size] = window[name][op.OUTPUT_INDEX + 1:op.OUTPUT_INDEX + 1 + r].reshape(r, size)
        have = min(frame, r)
        j = np.arange(1, have + 1)                      # past offsets -1 .. -have
        total = w[r] * row + w[r + 1:] @ self.future
        weight = w[r:].sum()
        if have:
            total += w[r - j] @ self.ring[(frame - j) % r]
            weight += w[r - j].sum()
        self.ring[frame % r] = row
        return {name: None for name in handed} | unflatten(total / weight, self.layout, self.rotations, dtype)
