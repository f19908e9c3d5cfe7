"""The online (live-equivalent) protocol, defined once for the engine and the evaluator (docs/references.md#online-protocol).

Frame i of a take is estimated from a window of PAST past frames, the current one and FUTURE future
frames (26 frames), and the output is read at index PAST (20): 5 frames (83 ms at 60 fps) of latency.
Frame indices outside the take are clamped to [0, T-1]: at the start the first frame is repeated into
the past (what TransPose's `forward_online` does when its buffer is empty), and when a take ends the last
frame is repeated into the future (what a live stream's flush does).
"""
import numpy as np

PAST = 20
FUTURE = 5
WINDOW = PAST + 1 + FUTURE  # 26
OUTPUT_INDEX = PAST  # 20
LATENCY = FUTURE  # a frame pushed at time t releases the pose of frame t - LATENCY


def window_indices(i, num_frames):
    """Frame indices (WINDOW,) of the window that estimates frame i of a take of num_frames frames."""
    return np.clip(np.arange(i - PAST, i + FUTURE + 1), 0, num_frames - 1)


def all_window_indices(num_frames, start=0, stop=None):
    """(N, WINDOW) window indices for frames start..stop-1 (vectorised window_indices)."""
    stop = num_frames if stop is None else stop
    frames = np.arange(start, stop)[:, None]
    return np.clip(frames + np.arange(-PAST, FUTURE + 1)[None, :], 0, num_frames - 1)
