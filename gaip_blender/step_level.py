"""Step leveling: the ground stays where it was from one footstep to the next, unless it clearly rose (numpy).

With a foot planted, the fusion (gaip_blender.root_motion) holds that foot still in the world, heights
included. A new footstep is therefore planted at whatever height the pose's legs give it as it takes over,
and the pose's error in that height carries into every later step. On walkers the pose model never saw,
the root sank by 12.5 cm over the HDM05 report walks (2-3 s each, on every clip) and rose by 9 cm over the
held-out CMU walks (3.4 s): about 2 cm a step, and most of what kept their drift over 10 % of the path
(docs/results.md, "Step leveling").

A stance here is a run of at least MIN_FRAMES frames on which the supporting foot (the more likely one, as
the fusion picks it) has a contact probability of at least the fusion's `high`: the frames on which the
fusion holds that foot fully still. Its height is the supporting foot joint's world height (root +
root-relative foot). When a stance's height differs from the stance before by less than `max_step`
metres, the root's height from that stance on is lowered by `strength` times the difference; a larger
step (a stair, a box, a kerb) is kept as the pose has it. A strength of 0 returns the trans it was given.

- offline (`take_translation`): a stance's height is its median, and the correction ramps in over the
  RAMP frames before the stance starts (the swing and the double support before it; where the stance before
  ends later than that, the ramp still takes RAMP frames, so the root never jumps);
- online and live (`LevelStream`, `online_translation`): a stance is known on its MIN_FRAMES-th frame,
  its height is the one on that frame, and the correction ramps in over the RAMP frames after it.

Either way the root's height moves by at most |difference| / RAMP a frame, and horizontal travel is
untouched. The foot lock after it keeps planted feet on their spots by bending the legs.
"""
import numpy as np

from .bounded import number_in, positive_up_to
from .root_motion import DEFAULT_HIGH, FOOT_JOINTS, supporting

MIN_FRAMES = 3   # frames of full contact that make a stance
RAMP = 6         # frames over which a correction comes in
MAX_STEP_LIMIT = 1.0  # m: the largest max_step a card may set
DEFAULT_MAX_STEP_M = 0.1  # m: the max_step of a card that sets a strength without one


def check_strength(strength):
    """A strength in [0, 1] as a float, else ValueError."""
    return number_in(strength, "step leveling strength", 0.0, 1.0)


def check_max_step(max_step):
    """A step in (0, MAX_STEP_LIMIT] m as a float, else ValueError."""
    return positive_up_to(max_step, "step leveling max_step (m)", MAX_STEP_LIMIT)


def stances(contact, high=DEFAULT_HIGH):
    """[(start, stop, foot)] of the take's stances (frames start .. stop-1, foot 0 left / 1 right)."""
    side, prob = supporting(contact)
    key = np.where(prob >= high, side, -1)           # the supporting foot on full-contact frames, else -1
    if not len(key):
        return []
    edges = np.flatnonzero(np.diff(key)) + 1
    starts, stops = np.r_[0, edges], np.r_[edges, len(key)]
    keep = (key[starts] >= 0) & (stops - starts >= MIN_FRAMES)
    return [(int(a), int(b), int(key[a])) for a, b in zip(starts[keep], stops[keep])]


def take_translation(trans, joints, contact, strength, max_step, high=DEFAULT_HIGH):
    """Offline: trans (T,3) with each stance's small height step to the one before taken out of the root's
    height; joints (T,24,3) the root-relative joints of the pose keyed with it, contact (T,2)."""
    strength, max_step = check_strength(strength), check_max_step(max_step)
    trans = np.array(trans, np.float64)
    if not strength or len(trans) < 2:
        return trans
    feet = np.asarray(joints, np.float64)[:, list(FOOT_JOINTS), 1]
    change = np.zeros(len(trans))   # the offset's change per frame: each correction spread over its ramp
    before = None        # height of the stance before
    for start, stop, foot in stances(contact, high):
        height = float(np.median(trans[start:stop, 1] + feet[start:stop, foot]))
        if before is not None and abs(height - before) < max_step:
            first = max(start - RAMP, 0)   # the ramp's frames, first .. start, even where the stance before ends later
            change[first:start + 1] -= strength * (height - before) / (start - first + 1)
        before = height
    trans[:, 1] += np.cumsum(change)
    return trans


class LevelStream:
    """step(trans (3,), joints (24,3), contact (2,)) -> the leveled trans (3,), one frame at a time."""

    def __init__(self, strength, max_step, high=DEFAULT_HIGH):
        self.strength, self.max_step = check_strength(strength), check_max_step(max_step)
        self.high = float(high)
        self.reset()

    def reset(self):
        self.offset = 0.0
        self._ramps = []      # [frames left, per-frame change] of the corrections coming in
        self._run = None      # [foot, frames] of the full-contact run going on
        self._before = None   # height of the last stance known

    def step(self, trans, joints, contact):
        left, right = (float(c) for c in np.asarray(contact).reshape(2))
        foot = 1 if right > left else 0
        if (right if foot else left) >= self.high:
            if self._run is None or self._run[0] != foot:
                self._run = [foot, 0]
            self._run[1] += 1
            if self._run[1] == MIN_FRAMES:    # a stance is known: its height against the one before
                height = float(trans[1]) + float(np.asarray(joints)[FOOT_JOINTS[foot], 1])
                if self._before is not None and abs(height - self._before) < self.max_step and self.strength:
                    self._ramps.append([RAMP, -self.strength * (height - self._before) / RAMP])
                self._before = height
        else:
            self._run = None
        for ramp in self._ramps:
            self.offset += ramp[1]
            ramp[0] -= 1
        self._ramps = [r for r in self._ramps if r[0] > 0]
        out = np.array(trans, np.float64)
        out[1] += self.offset
        return out


def online_translation(trans, joints, contact, strength, max_step, high=DEFAULT_HIGH):
    """A take's trans (T,3) leveled as the live stream levels it (LevelStream over every frame)."""
    trans = np.asarray(trans, np.float64)
    if not check_strength(strength) or len(trans) < 2:
        return trans
    stream = LevelStream(strength, max_step, high)
    return np.array([stream.step(trans[t], joints[t], contact[t]) for t in range(len(trans))])
