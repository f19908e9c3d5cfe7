"""Sensor anchoring: each bone that carries a sensor turns towards the orientation its sensor measures (numpy).

The network predicts the world orientation of every reduced joint, the five sensor bones included
(forearms, lower legs, head), although its input already holds their calibrated orientations; on unseen
subjects its forearms and shins come out about 6-7 degrees off what their sensors say. Anchoring turns
only each sensor bone's own joint (elbow, knee, head) so that the bone's world orientation moves the
`strength` share of the way, along the geodesic, from the predicted orientation to the measured one.
Everything above that joint keeps the network's pose; everything below keeps its local rotations, so a
hand or a foot follows its bone. The pelvis needs nothing: the graph already gives the root the pelvis
sensor's orientation.

The turn that anchoring adds to each bone (the geodesic from predicted to measured, as an axis-angle)
is smoothed over time before it is applied: a Gaussian of CORRECTION_SIGMA frames, cut at +-RADIUS frames
and renormalised where it runs past either end of the frames given. What anchoring corrects (the
network's error, the calibration's residual) changes slowly, while a real sensor's noise is white; with
the turn smoothed, the anchored bones take the former and leave most of the latter, which would
otherwise pass straight into the output's jitter. RADIUS is the online window's future
(online_protocol.FUTURE), so the online output frame (index 20 of its window) gets the full kernel and a
window is anchored alone: a live stream and a whole take solved online anchor alike.

Strength 1 makes each sensor bone follow its sensor fully (up to that smoothing): with perfect synthetic
sensors the anchored bones' error is then nearly zero by construction, so clean figures flatter
anchoring; the honest test is with noisy, calibrated sensors. 0 is off. How the defaults were chosen:
docs/results.md, "Sensor anchoring".
"""
from functools import lru_cache

import numpy as np

from . import online_protocol as op
from .rotations import axis_angle_to_matrix, matmul_rows, matmul_t_rows, matrix_to_axis_angle, rodrigues_entries
from .skeleton import IMU_JOINTS, PARENTS

DEFAULT_STRENGTH = 1.0
CORRECTION_SIGMA = 3.0  # frames
RADIUS = op.FUTURE
ANCHORS = tuple((int(j), s) for s, j in enumerate(IMU_JOINTS) if PARENTS[j] >= 0)  # (joint, sensor), root left out


@lru_cache(maxsize=8)
def _taps(sigma):
    """The correction kernel's taps at offsets -RADIUS .. RADIUS (sigma 0: the turn unsmoothed)."""
    if sigma == 0:
        return np.eye(1, 2 * RADIUS + 1, RADIUS)[0]
    return np.exp(-0.5 * (np.arange(-RADIUS, RADIUS + 1) / sigma) ** 2)


def _ancestors(joints):
    """The joints above `joints`, parents before children."""
    need = set()
    for j in joints:
        p = PARENTS[j]
        while p >= 0:
            need.add(int(p))
            p = PARENTS[p]
    return tuple(sorted(need))  # SMPL numbers every parent before its children


_CHAIN = list(_ancestors([j for j, _ in ANCHORS]))
_JOINTS = [j for j, _ in ANCHORS]
_SENSORS = [s for _, s in ANCHORS]
_PARENTS_OF = [int(PARENTS[j]) for j in _JOINTS]


def check_strength(strength):
    """A strength in [0, 1] as a float, else ValueError."""
    try:
        value = float(strength)
    except (TypeError, ValueError):
        raise ValueError(f"sensor anchoring strength must be a number in 0..1, got {strength!r}") from None
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"sensor anchoring strength must be in 0..1, got {value:g}")
    return value


@lru_cache(maxsize=8)
def _kernel(num, sigma):
    """(num, num) the correction kernel as a matrix, rows renormalised (short spans: one product)."""
    k = np.zeros((num, num))
    for tap, shift in zip(_taps(sigma), range(-RADIUS, RADIUS + 1)):
        k += tap * np.eye(num, k=shift)
    return k / k.sum(axis=1, keepdims=True)


def smooth_over_time(x, sigma=CORRECTION_SIGMA):
    """x (...,T,K,3) -> the same smoothed along T by the correction kernel (renormalised at the ends)."""
    num = x.shape[-3]
    if num <= 64:
        return np.einsum("ts,...skc->...tkc", _kernel(num, float(sigma)), x)
    out = np.zeros_like(x)
    weight = np.zeros(num)
    for tap, shift in zip(_taps(float(sigma)), range(-RADIUS, RADIUS + 1)):
        a, b = max(0, -shift), min(num, num - shift)
        if a >= b:
            continue
        out[..., a:b, :, :] += tap * x[..., a + shift:b + shift, :, :]
        weight[a:b] += tap
    return out / weight[:, None, None]


def _log(r):
    """Axis-angle (...,3) of rotations (...,3,3). Closed form from the trace and the skew part, a fraction of
    rotations.matrix_to_axis_angle's quaternion route on the few rows a live push has; turns past ~150
    degrees, where the closed form loses the axis, go through that route."""
    out, wide = _log_closed(lambda i, j: r[..., i, j])
    if wide.any():
        out[wide] = matrix_to_axis_angle(r[wide])
    return out


_SKEW_PICK = np.array([[3, 2, 1], [2, 3, 0], [1, 0, 3]])        # [v]x from (x, y, z, 0)
_SKEW_SIGN = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])


def _exp(v):
    """Rotations (...,3,3) of axis-angles v (...,3): rotations.axis_angle_to_matrix's Rodrigues formula as
    I + a K + b K^2 with K = [v]x, in a third of its array steps (the few rows of a live push)."""
    t = np.sqrt(np.einsum("...i,...i->...", v, v))
    small = t < 1e-6
    safe = np.where(small, 1.0, t)
    a = np.where(small, 1.0, np.sin(t) / safe)[..., None, None]
    b = np.where(small, 0.5, (1.0 - np.cos(t)) / (safe * safe))[..., None, None]
    k = np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1)[..., _SKEW_PICK] * _SKEW_SIGN
    return np.eye(3) + a * k + b * (k @ k)


def _log_closed(entry):
    """(axis-angle (..., 3), where the closed form loses the axis (...)) from entry(i, j), the arrays of
    the matrices' entries (i, j)."""
    w = 0.5 * np.stack([entry(2, 1) - entry(1, 2), entry(0, 2) - entry(2, 0), entry(1, 0) - entry(0, 1)], -1)
    c = 0.5 * (entry(0, 0) + entry(1, 1) + entry(2, 2) - 1.0)
    s = np.sqrt((w * w).sum(-1))
    return w * (np.arctan2(s, c) / np.maximum(s, 1e-12))[..., None], c < -0.85   # angle / sin -> 1 as s -> 0


def _turns(pose, ori, sigma):
    """(the sensor bones' local rotations (...,T,K,3,3) float64, each bone's turn to its sensor (...,T,K,3),
    smoothed along T)."""
    chain = pose[..., _CHAIN, :, :].astype(np.float64)      # one contiguous copy of what the products need
    glob = {0: chain[..., 0, :, :]}
    for i, j in enumerate(_CHAIN[1:], 1):   # world orientations of the sensor bones' parents and above
        glob[j] = glob[int(PARENTS[j])] @ chain[..., i, :, :]
    own_local = pose[..., _JOINTS, :, :].astype(np.float64)
    own = np.stack([glob[p] for p in _PARENTS_OF], axis=-3) @ own_local
    measured = np.asarray(ori, np.float64)[..., _SENSORS, :, :]
    return own_local, smooth_over_time(_log(np.swapaxes(own, -1, -2) @ measured), sigma)


LONG = 256  # frames from which a single take is anchored with time as the last axis (_anchor_long)
LONG_DTYPE = np.float32  # its products: the take's pose is float32, and they cost half as much (6e-8 apart)


def _anchor_long(pose, ori, strength, sigma):
    """anchor() of one take (T, 24, 3, 3) with the matrices' time as their last axis: the same arithmetic as
    _turns, smooth_over_time and axis_angle_to_matrix, on rows of T values (numpy's stacked 3x3 products
    cost about twice as much on a take)."""
    rows = np.ascontiguousarray(np.moveaxis(pose[:, _CHAIN + _JOINTS], 0, -1), LONG_DTYPE)   # (C + K, 3, 3, T)
    glob = {0: rows[0]}
    for i, j in enumerate(_CHAIN[1:], 1):
        glob[j] = matmul_rows(glob[int(PARENTS[j])], rows[i])
    own_local = rows[len(_CHAIN):]
    own = matmul_rows(np.stack([glob[p] for p in _PARENTS_OF]), own_local)
    rel = matmul_t_rows(own, np.ascontiguousarray(np.moveaxis(np.asarray(ori)[:, _SENSORS], 0, -1), LONG_DTYPE))
    rel = rel.astype(np.float64)   # the log's arctan2 and the exp's 1 - cos want the precision
    turn, wide = _log_closed(lambda i, j: rel[:, i, j])                                # (K, T, 3)
    if wide.any():
        k, t = np.nonzero(wide)
        turn[k, t] = matrix_to_axis_angle(rel[k, :, :, t])
    v = strength * np.swapaxes(smooth_over_time(np.swapaxes(turn, 0, 1), sigma), 0, 1)   # (K, T, 3) again
    turn_m = np.empty(own_local.shape)
    for i, row in enumerate(rodrigues_entries(v[..., 0], v[..., 1], v[..., 2])):
        for j, value in enumerate(row):
            turn_m[:, i, j] = value
    out = pose.copy()
    out[:, _JOINTS] = np.moveaxis(matmul_rows(own_local, turn_m), -1, 0)
    return out


def anchor(pose, ori, strength=DEFAULT_STRENGTH, sigma=CORRECTION_SIGMA):
    """pose (...,T,24,3,3) local rotations, ori (...,T,6,3,3) the sensor bones' measured world orientations
    (the engine's input, for the same frames) -> the anchored pose, a new array of pose's dtype; `pose`
    itself when strength is 0. T is the time axis the turn is smoothed along (a take, or one window).
    sigma: the turn's kernel in frames (the engine uses CORRECTION_SIGMA; 0 applies each frame's own turn)."""
    strength = check_strength(strength)
    if strength == 0.0:
        return pose
    pose = np.asarray(pose)
    if pose.ndim == 4 and pose.shape[0] >= LONG:
        return _anchor_long(pose, ori, strength, sigma)
    own_local, turn = _turns(pose, ori, sigma)
    out = pose.copy()
    # the bone's world orientation becomes own @ exp(turn): its local one, parent^T own exp(turn), is
    # local @ exp(turn)
    out[..., _JOINTS, :, :] = own_local @ axis_angle_to_matrix(strength * turn)
    return out


def anchor_windows(pose, ori, strength=DEFAULT_STRENGTH):
    """Online windows: pose (...,WINDOW,24,3,3), ori (...,WINDOW,6,3,3). The online output reads only rows
    OUTPUT_INDEX .. WINDOW-1 of a window (online_blend, output_smoothing), so only those rows are anchored,
    from the turns of rows OUTPUT_INDEX - RADIUS onwards: the same values as anchoring the whole window,
    for under half the work. The earlier rows are left as the graph gave them. Returns a new array (pose
    itself when strength is 0)."""
    strength = check_strength(strength)
    if strength == 0.0:
        return pose
    first = op.OUTPUT_INDEX - RADIUS
    pose = np.asarray(pose)
    own_local, turn = _turns(pose[..., first:, :, :, :], np.asarray(ori)[..., first:, :, :, :], CORRECTION_SIGMA)
    out = pose.copy()
    read = out[..., op.OUTPUT_INDEX:, :, :, :]       # a view: rows OUTPUT_INDEX.. written in place
    read[..., _JOINTS, :, :] = own_local[..., RADIUS:, :, :, :] @ _exp(strength * turn[..., RADIUS:, :, :])
    return out
