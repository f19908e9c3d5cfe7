"""Timestamps -> a regular frame grid. A record lands on the frame its time falls on, so a gap (dropped
or damaged records, a sensor hub that paused) becomes missing frames there instead of moving every
later frame earlier.

A record is placed by its step from the record before (round(dt * fps), at least one frame), not by
round(t * fps): live clocks jitter and drift against the nominal rate, and absolute rounding would turn
that drift into invented gaps and collisions. A step under half a frame, backwards or not finite (a
duplicated or out-of-order timestamp) places the record right after the one before, and is counted.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

# A grid may hold at most MISSING_PER_RECORD missing frames per record plus MISSING_ALLOWANCE_S of them:
# beyond that the timestamps are implausible, and a garbage time in a small file must not allocate
# gigabytes.
MISSING_PER_RECORD = 3
MISSING_ALLOWANCE_S = 10.0


@dataclass
class Grid:
    frame: np.ndarray  # (N,) int64: the grid frame of each record, strictly increasing
    length: int  # frames in the grid (last record's frame + 1)
    out_of_order: int  # records placed after the one before instead of at their own time

    @property
    def regular(self):
        return self.length == len(self.frame)

    def sources(self):
        """(src (length,) int: the record each frame takes its values from (the one at or before it,
        the first record before the first), present (length,) bool: a record falls on the frame)."""
        rec_at = np.full(self.length, -1, np.int64)
        rec_at[self.frame] = np.arange(len(self.frame))
        src = np.maximum.accumulate(rec_at)
        return np.maximum(src, 0), rec_at >= 0

    def times(self, t, fps):
        """(length,) seconds: each record's own time, and for a missing frame the time one frame
        period after another from the record it takes its values from."""
        src, _ = self.sources()
        return np.asarray(t, np.float64)[src] + (np.arange(self.length) - self.frame[src]) / fps


def frame_grid(t, fps, path=None, field="t"):
    """The grid of records at times t (N,) seconds since the recording's start (frame 0 at t = 0).
    InputError naming the field when the timestamps leave more frames empty than is plausible."""
    t = np.asarray(t, np.float64).reshape(-1)
    n = len(t)
    if n == 0:
        return Grid(np.zeros(0, np.int64), 0, 0)
    with np.errstate(invalid="ignore", over="ignore"):
        steps = np.rint(np.diff(t) * fps)
        first = np.rint(t[0] * fps)
        odd = ~(steps >= 1)
        steps[odd] = 1
        if not 0 <= first < np.inf:
            first = 0.0
        pos = first + np.concatenate([[0.0], np.cumsum(steps)])
    missing = pos[-1] + 1 - n
    if not missing <= MISSING_PER_RECORD * n + MISSING_ALLOWANCE_S * fps:
        jumps = np.diff(pos, prepend=-1.0) - 1  # missing frames before each record
        k = int(np.argmax(jumps))
        raise InputError(f"the timestamps leave {missing:.4g} frames ({missing / fps:.4g} s) without a record "
                         f"against {n} recorded; the largest jump ({jumps[k] / fps:.4g} s) is before record {k}",
                         path=path, field=field)
    return Grid(pos.astype(np.int64), int(pos[-1]) + 1, int(odd.sum()))


def gap_note(grid, times, fps):
    """One line describing the gaps of a grid (times: the grid's (length,) seconds), or None."""
    if grid.regular:
        return None
    _, present = grid.sources()
    missing = ~present
    starts = np.flatnonzero(missing & ~np.concatenate([[False], missing[:-1]]))
    ends = np.flatnonzero(missing & ~np.concatenate([missing[1:], [False]])) + 1
    longest = int(np.argmax(ends - starts))
    size = int(ends[longest] - starts[longest])
    return (f"{int(missing.sum())} frames without a record in {len(starts)} gap(s) of the timestamps (longest "
            f"{size} frames, {size / fps:.3g} s, from {times[starts[longest]]:.3f} s): held from the record "
            "before (before the first record: from it) and flagged missing")


def order_note(grid):
    if not grid.out_of_order:
        return None
    return (f"{grid.out_of_order} records with a duplicated, backwards or non-finite timestamp were placed "
            "one frame after the record before")


def since_first(t):
    """t (N,) relative to its first finite value (CSV and MVNX times start anywhere), or None."""
    t = np.asarray(t, np.float64)
    finite = np.flatnonzero(np.isfinite(t))
    if len(finite) == 0:
        return None
    return t - t[finite[0]]
