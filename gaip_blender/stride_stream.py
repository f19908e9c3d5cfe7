"""Stride scaling one frame at a time, from the gait cycles already known: the live stream's and the online
solve's (numpy).

gaip_blender.stride_scale scales a take's root offline, from the cycles around each frame, before and after
it. Online a frame can only use cycles that are over. A cycle (mid-stance to mid-stance of one foot) is
known once its second stance has ended, that is once the contact head has been up for more than
stride_scale.STANCE_GAP frames: about half a cycle after the cycle's middle. From that frame on, the root's
horizontal steps are scaled by 1 + strength * (m - 1), m the median ratio of the known cycles that ended (their
second mid-stance) within CAUSAL_HORIZON_S before the frame; with none that recent, 1 (the fusion's own
travel). A
cycle's ratio is stride_scale's: the same stances, update, turn rate, gain and gate, over frames kept in a
ring buffer of BUFFER_S seconds (a cycle reaching further back than that is skipped). Heights and the first
frame stay the fusion's.

`online_translation` runs the stream over a whole take, so a take solved online and the live stream scale
alike. A push costs about 30 us (a cycle's update, when one ends, about 100 us more; bench: +0.05 ms at p50).
"""
import statistics

import numpy as np

from . import stride_scale as ss

CAUSAL_HORIZON_S = 0.75  # seconds; chosen on the online walks of training and HDM05 bd, docs/results.md
BUFFER_S = 6.0
_ANKLES = [j for _, j in ss.LEGS]


class _Foot:
    __slots__ = ("down", "run", "up_for", "last_mid")

    def __init__(self):
        self.down, self.run, self.up_for, self.last_mid = False, None, 0, None


class StrideStream:
    """step(fused root, keyed joints, contact, lower-leg sensors) -> the scaled root, frame by frame."""

    def __init__(self, fps, strength, gain=1.0, max_miss=None):
        self.fps = float(fps)
        self.strength = ss.check_strength(strength)
        self.gain = ss.check_gain(gain)
        self.max_miss = ss.check_max_miss(max_miss)
        self.size = int(round(BUFFER_S * self.fps))
        self.horizon = CAUSAL_HORIZON_S * self.fps
        self.reset()

    def reset(self):
        self._lever = np.zeros((self.size, 2, 3))
        self._acc = np.zeros((self.size, 2, 3))
        self._ankle = np.zeros((self.size, 2, 3))
        self.t = -1
        self._feet = (_Foot(), _Foot())
        self._cycles = []       # (last frame, ratio) of the known cycles, in the order they became known
        self._fused = None      # the last frame's fused root
        self._out = None        # and its scaled one

    def step(self, trans, joints, contact, shank_ori, shank_acc):
        """trans (3,) this frame's fused root, joints (24,3) the keyed pose's root-relative joints, contact (2,),
        shank_ori (2,3,3) and shank_acc (2,3) the lower-leg sensors' (stride_scale.LEGS order) -> the scaled
        root (3,) float64."""
        self.t += 1
        t, slot = self.t, self.t % self.size
        trans = np.asarray(trans, np.float64)
        self._lever[slot] = np.einsum("lij,lj->li", np.asarray(shank_ori, np.float64), ss.SHINS)
        self._acc[slot] = shank_acc
        self._ankle[slot] = trans + np.asarray(joints, np.float64)[_ANKLES]
        for f in (0, 1):
            mid = self._stance(self._feet[f], float(contact[f]), t)
            if mid is not None:
                self._cycle(f, mid)
        if self._out is None:
            out = trans.copy()
        else:
            k = self._factor(t)
            out = np.array([self._out[0] + k * (trans[0] - self._fused[0]), trans[1],
                            self._out[2] + k * (trans[2] - self._fused[2])])
        self._fused, self._out = trans, out
        return out

    @staticmethod
    def _stance(foot, p, t):
        """stride_scale.mid_stances, one frame at a time: the mid-stance frame of a stance that ends now (its
        gap has passed STANCE_GAP, so no later frame can extend it), else None."""
        foot.down = p > (ss.STANCE_OFF if foot.down else ss.STANCE_ON)
        if not foot.down:
            foot.up_for += 1
            if foot.run is not None and foot.up_for > ss.STANCE_GAP:
                (a, b), foot.run = foot.run, None
                if b - a >= ss.MIN_STANCE:
                    return (a + b - 1) // 2
            return None
        if foot.run is not None and foot.up_for <= ss.STANCE_GAP:
            foot.run[1] = t + 1
        else:
            foot.run = [t, t + 1]
        foot.up_for = 0
        return None

    def _cycle(self, f, mid):
        foot = self._feet[f]
        prev, foot.last_mid = foot.last_mid, mid
        if prev is None or not ss._cycle_ok(prev, mid, self.fps):
            return
        lo, hi = max(prev - ss.RATE_HALF, 0), min(mid + ss.RATE_HALF, self.t)
        if lo <= self.t - self.size:     # out of the buffer
            return
        rows = np.arange(lo, hi + 1) % self.size
        lever, acc = self._lever[rows, f], self._acc[rows, f]
        rate = np.stack([ss._rate(lever, prev - lo, self.fps), ss._rate(lever, mid - lo, self.fps)])
        ends = self._ankle[[prev % self.size, mid % self.size], f]
        ratio = ss._cycle_ratio(lever[prev - lo:mid - lo + 1], rate, acc[prev - lo:mid - lo + 1], ends, self.fps,
                                self.gain, self.max_miss)
        if ratio is not None:
            self._cycles.append((mid, ratio))

    def _factor(self, t):
        # by each cycle's end: a foot's cycle may become known after a later-ending one of the other foot
        self._cycles = [c for c in self._cycles if c[0] >= t - self.horizon]
        if not self._cycles or not self.strength:
            return 1.0
        return 1.0 + self.strength * (statistics.median(r for _, r in self._cycles) - 1.0)


def online_translation(trans, joints, contact, ori, acc, fps, strength, gain=1.0, max_miss=None):
    """A take's fused root (T,3) scaled as the live stream scales it (StrideStream over every frame); joints
    (T,24,3) the keyed pose's root-relative joints, contact (T,2), ori (T,6,3,3), acc (T,6,3)."""
    trans = np.asarray(trans, np.float64)
    if not ss.check_strength(strength) or len(trans) < 2:
        return trans
    stream = StrideStream(fps, strength, gain, max_miss)
    ori = np.asarray(ori)[:, ss.LEG_SENSORS]
    acc = np.asarray(acc, np.float64)[:, ss.LEG_SENSORS]
    return np.array([stream.step(trans[t], joints[t], contact[t], ori[t], acc[t]) for t in range(len(trans))])
