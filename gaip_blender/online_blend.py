"""Online blend: the estimate of frame t is the weighted mean of every window that already holds it.

When the newest frame is t + FUTURE, the windows whose output index PAST falls on t - j (j = 0 ..
FUTURE - 1) have all been run, and each holds frame t at index PAST + j, with FUTURE - j frames after it.
Their outputs for t are already computed, so blending them costs no graph call and no latency. The weight
of each is the number of frames after t that it saw (5, 4, 3, 2, 1): the window read at PAST counts most.
Rotations are averaged as matrices and brought back to a rotation by Gram-Schmidt on the first two
columns (the same map as the network's 6D output); joint positions are averaged as they are. The
engine blends the pose and the joints; the root fusion keeps each window's index-20 outputs (on them
the root drifts less: docs/results.md, "The online blend") and root_motion.plant_offset keeps the
blended pose's supporting foot where the fused foot stood. The blend averages away the window-to-window disagreement that makes online output jitter
more than offline output (docs/references.md#online-protocol). At a take's start a frame has fewer windows
(frame 0 only its own) and the weights present are renormalised.
"""
import numpy as np

from . import online_protocol as op
from .rotations import gram_schmidt

WEIGHTS = np.arange(op.FUTURE, 0, -1, dtype=np.float64)  # (5, 4, 3, 2, 1) for j = 0 .. FUTURE - 1
SPAN = len(WEIGHTS)
# weight present at frame t once every window holding it has run: frame t has min(t + 1, SPAN) of them
_WEIGHT_UP_TO = np.cumsum(WEIGHTS)


def finish(name, mean, rotations, dtype):
    """A mean of outputs -> the output: rotations back to rotations (Gram-Schmidt), the rest as it is."""
    return (gram_schmidt(mean) if name in rotations else mean).astype(dtype)


def flat_layout(shapes):
    """name -> shape of one frame's output -> ([(name, shape, offset, size)], width): the outputs side by
    side in one flat row, so a frame's mean is a few array operations whatever their number."""
    layout, at = [], 0
    for name, shape in shapes.items():
        size = int(np.prod(shape))
        layout.append((name, tuple(shape), at, size))
        at += size
    return layout, at


def unflatten(row, layout, rotations, dtype):
    """A flat mean row -> name -> output (finish)."""
    return {name: finish(name, row[at:at + size].reshape(shape), rotations, dtype)
            for name, shape, at, size in layout}


class TakeBlend:
    """Whole take in batches of windows: add(start, name -> (n, WINDOW, ...)) for rows start .. start+n-1 in
    order, then result(). Memory: one (T, ...) sum per output."""

    def __init__(self, num, rotations=("pose",)):
        self.num, self.rotations = int(num), rotations
        self.total = {}

    def add(self, start, windows):
        for name, w in windows.items():
            if w is None:
                continue
            n = w.shape[0]
            total = self.total.setdefault(name, np.zeros((self.num,) + w.shape[2:], np.float64))
            for j in range(SPAN):
                stop = min(start + n + j, self.num)
                if start + j < stop:
                    total[start + j:stop] += WEIGHTS[j] * w[:stop - start - j, op.OUTPUT_INDEX + j]

    def result(self, dtype=np.float32):
        """After every row 0 .. num-1 was added."""
        weight = _WEIGHT_UP_TO[np.minimum(np.arange(self.num), SPAN - 1)]
        out = {}
        for name, total in self.total.items():
            out[name] = finish(name, total / weight.reshape((self.num,) + (1,) * (total.ndim - 1)), self.rotations,
                               dtype)
        return out


class StreamBlend:
    """Live: add(frame, name -> (WINDOW, ...)) for the window read at `frame` (frames in order, from 0),
    then pop(frame) -> name -> blended (...) of that frame, which no later window changes. Each window
    leaves its rows PAST .. PAST + SPAN - 1 (one flat row per frame, all outputs side by side) in a ring of
    the last SPAN windows, and a frame is one gather and one weighted sum: a few array operations per
    frame, whatever the number of outputs."""

    def __init__(self, rotations=("pose",)):
        self.rotations = rotations
        self.reset()

    def reset(self):
        self.layout = None  # [(name, shape, offset, size)] fixed by the first add
        self.rows = None  # (SPAN windows, SPAN rows, width): window slot = frame % SPAN

    def add(self, frame, windows):
        if self.layout is None:
            self.layout, width = flat_layout({name: w.shape[1:] for name, w in windows.items()})
            self.rows = np.zeros((SPAN, SPAN, width), np.float64)
        slot = self.rows[frame % SPAN]
        for name, _, at, size in self.layout:
            slot[:, at:at + size] = windows[name][op.OUTPUT_INDEX:op.OUTPUT_INDEX + SPAN].reshape(SPAN, size)

    def pop(self, frame, dtype=np.float32):
        have = min(frame + 1, SPAN)  # windows read at frame, frame - 1, ..., frame - have + 1
        j = np.arange(have)
        w = WEIGHTS[:have] / WEIGHTS[:have].sum()
        return unflatten(w @ self.rows[(frame - j) % SPAN, j], self.layout, self.rotations, dtype)
