"""Stride scaling: the root travels at least as far per gait cycle as the shank sensors say the feet did (numpy).

The fused root (gaip_blender.root_motion) moves as far as the pose's planted foot carries it. Where the
pose under-swings long strides (the unsensed thighs), the root falls short of the true path, and on
unseen walkers that shortfall is most of the drift. The lower-leg sensors measure the stride
themselves: between two mid-stances of one foot the ankle is almost still at both ends, so integrating
the sensor's free acceleration over the gait cycle, with the velocity known at both ends (a zero-velocity
update, ZUPT), gives how far the sensor moved; add the turn of the shank about the ankle and that is how
far the ankle moved. Its horizontal length over the horizontal travel of the same ankle as the take
has it (the fused root plus the pose's ankle, in the world) is the cycle's ratio. The root's horizontal
velocity is then scaled by 1 + strength * (ratio - 1), with the median ratio of the nearby cycles of both
feet. Heights and headings stay the fusion's. The translation card's `fusion.zupt_strength` sets the
strength (0 or absent: off; translation 1.7.0 and 1.8.0 ship 1 with the gate below, docs/results.md
"Stride scaling, gated").

The scaling only lengthens. A real ankle is not still at mid-stance (the foot rolls forward over its
sole), so the update under-measures a stride by a few per cent (measured per cycle against the true
ankle: 5 % on the training walks, 6-11 % on held-out walkers). A ratio under 1 is therefore no evidence
that the take over-travels, while one well over 1 is evidence that it under-travels; the ratio is
multiplied by the card's gain (what the update misses, chosen on training and selection walks) and
clipped to RATIO_RANGE, which starts at 1.

A cycle whose update does not close is left out. The velocity integrated from the first ZUPT point
misses the second one's by `miss`; with the ankle still at both ends and a constant acceleration bias,
that miss is the bias times the cycle's length (a few tenths of a m/s at the most for real sensors).
Where the ankle is not still at a mid-stance (a pivot, a sliding or dragging foot: dance, martial arts),
the miss is large, and so is the stride's error: measured per cycle, the miss and the stride error
correlate 0.6-0.9 on clean sensors, and on validation (dance, playground) the gate at 0.5 m/s keeps 85 of
158 cycles and takes the update's median stride error from 0.16 to 0.08 m (the take's own: 0.22).
`max_miss` (m/s, None: no gate) sets where it cuts.

The shank's turn rate at a ZUPT point is a least-squares slope over +-RATE_HALF frames, not a central
difference: 1 degree of white orientation noise moves a 0.34 m lever by 6 mm a frame, which a central
difference turns into 0.25 m/s of velocity error at both ends of the cycle and 0.26 m of stride error;
the slope over +-6 frames takes that to 0.11 m and leaves clean sensors at 0.10 m.

Details (docs/references.md#stride-scaling):
- a stance is where the contact head says the foot is down, with hysteresis (on above STANCE_ON, off
  below STANCE_OFF); stances at most STANCE_GAP frames apart are one, and one shorter than MIN_STANCE
  frames is ignored. The mid-stance frame (the middle of the stance) is a ZUPT point.
- at a ZUPT point the ankle is taken as still, so the sensor's velocity is the shank's turn about the
  ankle: v_site = -d/dt(r), r = R_shank (1 - SITE_FRACTION) * shin, the vector from the sensor site to the
  ankle. The velocity integrated from the first ZUPT point misses the second one's by e; e is taken out
  linearly over the cycle (what takes a constant acceleration bias out exactly).
- a cycle counts when it lasts MIN_CYCLE_S to MAX_CYCLE_S and the take's ankle moves at least
  MIN_TRAVEL_M in it: a walking stride. Shorter steps (dancing, stepping on the spot) are where the
  scaling pushed roots that should stay (chosen on validation and HDM05 bd, docs/results.md).
- the ratio at a frame is the median over the cycles whose middle is within the horizon of it (HORIZON_S
  unless the card sets `fusion.zupt_horizon_s`); with no cycle near, 1 (the fusion's own travel). The gate
  leaves gaps between the cycles it keeps, and a horizon of a few seconds bridges them (docs/results.md).
- this module scales a whole take, from the cycles before and after each frame (offline solves, the
  re-solve after a live take). A cycle is known only once its second stance has ended, so online solves
  and the live stream scale from the cycles already over (gaip_blender.stride_stream, when the card sets
  `fusion.zupt_online`).

The root's start and its heights are untouched, and the foot lock runs after it; a strength of 0 returns
the trans it was given. Where the lever arm comes from: the sensor sits on the upper shin, SITE_FRACTION
of the shin below the knee (the position mocap_data's IMU synthesis uses); a real strap sits somewhere
near there, and the lever only enters through the shank's turn at the two ZUPT points.
"""
import numpy as np

from .bounded import number_in, positive_up_to
from .skeleton import REST_OFFSETS

LEGS = ((2, 7), (3, 8))  # (sensor index, ankle joint) of the left and right lower leg; contact columns 0, 1
LEG_SENSORS = [s for s, _ in LEGS]
SITE_FRACTION = 0.15
STANCE_ON, STANCE_OFF = 0.6, 0.4
STANCE_GAP = 6  # frames
MIN_STANCE = 4  # frames
MIN_CYCLE_S, MAX_CYCLE_S = 0.5, 2.0
MIN_TRAVEL_M = 0.5  # metres: a stride, not a step on the spot
RATIO_RANGE = (1.0, 1.8)  # lengthen only (the update under-measures)
HORIZON_S = 0.6
RATE_HALF = 6  # frames either side of a ZUPT point for the shank's turn rate
SHINS = np.array([(1.0 - SITE_FRACTION) * np.asarray(REST_OFFSETS[j], np.float64) for _, j in LEGS])


def check_strength(strength):
    """A strength in [0, 1] as a float, else ValueError."""
    return number_in(strength, "stride scaling strength", 0.0, 1.0)


def check_gain(gain):
    """A gain in [1, 1.5] as a float (1: the update's stride as measured), else ValueError."""
    return number_in(gain, "stride scaling gain", 1.0, 1.5)


def check_horizon(horizon_s):
    """A horizon in (0, 30] s as a float (how far from a frame the cycles it scales by may lie), else ValueError."""
    return positive_up_to(horizon_s, "stride scaling horizon (s)", 30.0)


def check_max_miss(max_miss):
    """None (no gate) or a miss in (0, 10] m/s as a float, else ValueError."""
    if max_miss is None:
        return None
    return positive_up_to(max_miss, "stride scaling max_miss (m/s, None: no gate)", 10.0)


def mid_stances(prob):
    """Mid-stance frames of one foot, from its contact probabilities (T,)."""
    prob = np.asarray(prob, np.float64)
    mids, run, down, up_for = [], None, False, 0

    def close(run):
        if run is not None and run[1] - run[0] >= MIN_STANCE:
            mids.append((run[0] + run[1] - 1) // 2)

    for t, p in enumerate(prob):
        down = p > (STANCE_OFF if down else STANCE_ON)
        if not down:
            up_for += 1
            continue
        if run is not None and up_for <= STANCE_GAP:
            run[1] = t + 1
        else:
            close(run)
            run = [t, t + 1]
        up_for = 0
    close(run)
    return mids


def _cycle_ratio(lever, lever_rate, acc, ankle_world, fps, gain=1.0, max_miss=None):
    """Ratio of the ankle's horizontal travel by the sensor (ZUPT) to its travel in the take over one
    cycle, whose first and last rows are ZUPT points, times gain; None when the take's ankle barely moves
    or the update misses by more than max_miss (m/s). lever (n,3) sensor site to ankle, lever_rate (2,3)
    its time derivative at both ends, acc (n,3) the sensor's free acceleration, ankle_world (2,3) the
    take's ankle at both ends (root + root-relative joint)."""
    travel = (ankle_world[1] - ankle_world[0])[[0, 2]]
    taken = float(np.hypot(*travel))
    if taken < MIN_TRAVEL_M:
        return None
    v = np.empty_like(acc)
    v[0] = -lever_rate[0]
    v[1:] = -lever_rate[0] + np.cumsum(0.5 * (acc[1:] + acc[:-1]), axis=0) / fps
    miss = v[-1] + lever_rate[1]
    if max_miss is not None and float(np.sqrt(miss @ miss)) > max_miss:
        return None
    v -= miss[None] * (np.arange(len(v)) / (len(v) - 1))[:, None]
    ankle = (np.sum(0.5 * (v[1:] + v[:-1]), axis=0) / fps + lever[-1] - lever[0])[[0, 2]]
    return float(np.clip(gain * np.hypot(*ankle) / taken, *RATIO_RANGE))


def _cycle_ok(t0, t1, fps):
    return MIN_CYCLE_S * fps <= t1 - t0 <= MAX_CYCLE_S * fps


def levers(shank_ori):
    """(T,2,3) vectors from each lower-leg sensor site to its ankle; shank_ori (T,2,3,3)."""
    return np.einsum("tlij,lj->tli", np.asarray(shank_ori, np.float64), SHINS)


def _rate(lever, t, fps, half=None):
    """Time derivative of lever (T,3) at frame t: the least-squares slope over frames t-half .. t+half
    (RATE_HALF by default), cut at either end of the take."""
    half = RATE_HALF if half is None else half
    lo, hi = max(t - half, 0), min(t + half, len(lever) - 1)
    if hi <= lo:
        return np.zeros(3)
    x = np.arange(lo - t, hi - t + 1, dtype=np.float64)
    x -= x.mean()
    return (x @ lever[lo:hi + 1]) * fps / (x @ x)


def take_cycles(trans, joints, contact, ori, acc, fps, gain=1.0, max_miss=None):
    """(N,2) rows (middle frame, ratio) of every counting cycle of both feet, in a whole take.
    trans (T,3) the fused root, joints (T,24,3) the pose's root-relative joints, contact (T,2),
    ori (T,6,3,3), acc (T,6,3); gain and max_miss as in _cycle_ratio."""
    trans = np.asarray(trans, np.float64)
    joints = np.asarray(joints, np.float64)
    lev = levers(np.asarray(ori)[:, LEG_SENSORS])
    acc = np.asarray(acc, np.float64)
    rows = []
    for f, (sensor, ankle) in enumerate(LEGS):
        world = trans + joints[:, ankle]
        mids = mid_stances(np.asarray(contact)[:, f])
        for t0, t1 in zip(mids[:-1], mids[1:]):
            if not _cycle_ok(t0, t1, fps):
                continue
            rate = np.stack([_rate(lev[:, f], t0, fps), _rate(lev[:, f], t1, fps)])
            ratio = _cycle_ratio(lev[t0:t1 + 1, f], rate, acc[t0:t1 + 1, sensor], world[[t0, t1]], fps, gain,
                                 max_miss)
            if ratio is not None:
                rows.append((0.5 * (t0 + t1), ratio))
    return np.array(rows, np.float64).reshape(-1, 2)


def _scaled(trans, factor):
    """trans with each frame's horizontal step multiplied by factor (T,) (the step into frame t by
    factor[t]); the first frame and every height unchanged."""
    trans = np.asarray(trans, np.float64)
    out = trans.copy()
    if len(trans) > 1:
        step = np.diff(trans[:, [0, 2]], axis=0) * factor[1:, None]
        out[1:, [0, 2]] = trans[0, [0, 2]] + np.cumsum(step, axis=0)
    return out


def take_translation(trans, joints, contact, ori, acc, fps, strength, gain=1.0, max_miss=None, horizon_s=HORIZON_S):
    """Offline: trans (T,3) with its horizontal travel scaled per frame by the cycles whose middle lies within
    horizon_s of it (the card's fusion.zupt_horizon_s); joints (T,24,3) the root-relative joints of the pose
    that is keyed with it; gain and max_miss as in _cycle_ratio (the card's fusion.zupt_gain and
    fusion.zupt_max_miss)."""
    strength = check_strength(strength)
    gain, max_miss, horizon_s = check_gain(gain), check_max_miss(max_miss), check_horizon(horizon_s)
    if not strength or len(trans) < 2:
        return np.asarray(trans, np.float64)
    cycles = take_cycles(trans, joints, contact, ori, acc, fps, gain, max_miss)
    if not len(cycles):
        return np.asarray(trans, np.float64)
    frames = np.arange(len(trans))
    order = np.argsort(cycles[:, 0])
    mids, ratios = cycles[order, 0], cycles[order, 1]
    lo = np.searchsorted(mids, frames - horizon_s * fps, side="left")
    hi = np.searchsorted(mids, frames + horizon_s * fps, side="right")
    spans, where = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    medians = np.array([np.median(ratios[a:b]) if b > a else 1.0 for a, b in spans])
    ratio = medians[where.reshape(-1)]
    return _scaled(trans, 1.0 + strength * (ratio - 1.0))
