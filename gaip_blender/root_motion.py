"""Root translation from the translation graph's outputs: contact-weighted fusion and integration (numpy).

The translation graph (models/translation.onnx, gaip_blender.translation) gives per frame the
probability that each foot is on the ground (`contact` (T,2), left, right) and a root velocity
(`velocity` (T,3), m/s, SMPL world frame, y up). The pose graph's `joints` (T,24,3) are root-relative
and world-oriented, so a foot that stands still in the world moves the root by minus its own motion
relative to the root:  v_foot(t) = -(j_f(t) - j_f(t-1)) * fps. The supporting foot is the more
likely one; its contact probability p gives the weight w = foot_weight * clip((p - low) / (high -
low), 0, 1) and the root velocity is  w * v_foot + (1 - w) * velocity  (TransPose's fusion,
docs/references.md#root-translation; TransPose's foot_weight is 1). At w = 1 the planted foot's world
position does not move at all, vertically too: stairs, sitting down and standing up come from the
foot, jumps from the velocity branch; a foot_weight under 1 lets the velocity branch correct the
stride (less drift) at the price of a planted foot sliding by that share of the difference. `stride_gain`
scales the foot's share,  w * stride_gain * v_foot: the root then travels that much further per step
than the pose's own legs carry it (chosen on training walks, where the estimate under-travels otherwise;
the foot lock, gaip_blender.foot_lock, keeps the feet planted regardless). Nothing clamps to a floor
unless asked (`floor=True`: the lowest foot joint is kept at or above the rest pose's floor).

Positions follow SMPL's `trans`: the pelvis' world position is REST_OFFSETS[0] + trans. A take starts
at x = z = 0 with the height that puts its lowest foot joint on the rest pose's floor
(`start_translation`), so a take that starts standing keeps the armature's rest height.
"""
import numpy as np

from .skeleton import REST_OFFSETS, rest_joints

# How a bake keys the root's location: "on" = the estimate, "inplace" = held at the rest position on
# every frame, "off" = no location keys at all (the root keeps whatever location it has).
KEY_MODES = ("on", "inplace", "off")
FOOT_JOINTS = (10, 11)          # left_foot, right_foot (toe bases): the contact points
LOWEST_JOINTS = (7, 8, 10, 11)  # ankles and feet: what stands on the floor
DEFAULT_LOW, DEFAULT_HIGH = 0.5, 0.9
DEFAULT_FOOT_WEIGHT = 1.0
DEFAULT_STRIDE_GAIN = 1.0
FLOOR_Y = float(rest_joints()[list(LOWEST_JOINTS), 1].min())  # rest pose floor height (SMPL y)
PELVIS_Y = float(REST_OFFSETS[0][1])


def contact_weight(prob, low=DEFAULT_LOW, high=DEFAULT_HIGH):
    """Weight of the foot velocity for a contact probability (any shape)."""
    return np.clip((np.asarray(prob, dtype=np.float64) - low) / (high - low), 0.0, 1.0)


def start_translation(joints0):
    """trans (3,) of the first frame: x = z = 0, lowest foot joint on the rest floor."""
    low = float(np.asarray(joints0, dtype=np.float64)[list(LOWEST_JOINTS), 1].min())
    return np.array([0.0, FLOOR_Y - PELVIS_Y - low, 0.0])


def floor_height(joints):
    """(T,) the lowest trans y that keeps every foot joint of frame t at or above the floor."""
    low = np.asarray(joints, dtype=np.float64)[:, list(LOWEST_JOINTS), 1].min(axis=1)
    return FLOOR_Y - PELVIS_Y - low


def above_floor(trans, joints):
    """trans (T,3) or (3,), in place and returned, with each height raised to floor_height where the
    joints (T,24,3) or (24,3) of that frame would put a foot joint under the floor."""
    trans[..., 1] = np.maximum(trans[..., 1], floor_height(np.reshape(joints, (-1, 24, 3))).reshape(trans.shape[:-1]))
    return trans


def supporting(contact):
    """(T,) the supporting foot (the more likely one; the left on a tie) and (T,) its contact probability,
    of contact (T,2)."""
    contact = np.asarray(contact, dtype=np.float64).reshape(-1, 2)
    side = np.argmax(contact, axis=1)
    return side, contact[np.arange(len(side)), side]


def fused_velocity(contact, velocity, joints, fps, prev_joints=None, low=DEFAULT_LOW, high=DEFAULT_HIGH,
                   foot_weight=DEFAULT_FOOT_WEIGHT, stride_gain=DEFAULT_STRIDE_GAIN):
    """(T,3) root velocity in m/s. contact (T,2), velocity (T,3), joints (T,24,3); prev_joints (24,3):
    the joints of the frame before the first (None: the first frame has no foot velocity, only the
    network's)."""
    contact = np.asarray(contact, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    feet = np.asarray(joints, dtype=np.float64)[:, list(FOOT_JOINTS)]           # (T,2,3)
    before = np.concatenate([feet[:1] if prev_joints is None else
                             np.asarray(prev_joints, dtype=np.float64)[None, list(FOOT_JOINTS)], feet[:-1]])
    v_feet = -(feet - before) * fps                                              # (T,2,3)
    side, prob = supporting(contact)
    w = foot_weight * contact_weight(prob, low, high)
    if prev_joints is None and len(w):
        w[0] = 0.0
    return w[:, None] * stride_gain * v_feet[np.arange(len(side)), side] + (1.0 - w[:, None]) * velocity


def plant_offset(contact, keyed_joints, fused_joints, low=DEFAULT_LOW, high=DEFAULT_HIGH,
                 foot_weight=DEFAULT_FOOT_WEIGHT):
    """(T,3) to add to a trans fused from `fused_joints` when the pose that is keyed has `keyed_joints`
    (the online blend's): it puts the supporting foot of the keyed pose where the fused foot stood, with
    the fusion's own weight, so a planted foot does not slide by their difference. It is an offset per
    frame, not a velocity, so it adds no drift."""
    keyed = np.asarray(keyed_joints, dtype=np.float64).reshape(-1, 24, 3)
    fused = np.asarray(fused_joints, dtype=np.float64).reshape(-1, 24, 3)
    side, prob = supporting(contact)
    rows = np.arange(len(side))
    w = foot_weight * contact_weight(prob, low, high)
    foot = np.asarray(FOOT_JOINTS)[side]
    return -w[:, None] * (keyed[rows, foot] - fused[rows, foot])


def planted(trans, contact, keyed_joints, fused_joints, low=DEFAULT_LOW, high=DEFAULT_HIGH,
            foot_weight=DEFAULT_FOOT_WEIGHT, floor=False):
    """trans (T,3) or (3,) plus plant_offset; with floor=True the height is clamped again, for the keyed
    pose. The whole take (Engine.solve online) and the live stream (OnlineStream) both go through it."""
    trans = np.asarray(trans, dtype=np.float64)
    if trans.shape == (3,) and not floor:   # one live frame: the same arithmetic on Python floats
        side, w = _support(contact, low, high, foot_weight)
        foot = FOOT_JOINTS[side]
        keyed_foot = np.asarray(keyed_joints, dtype=np.float64)[foot].tolist()
        fused_foot = np.asarray(fused_joints, dtype=np.float64)[foot].tolist()
        return np.array([t + -w * (k - f) for t, k, f in zip(trans.tolist(), keyed_foot, fused_foot)])
    keyed = np.asarray(keyed_joints, dtype=np.float64).reshape(-1, 24, 3)
    out = trans.reshape(-1, 3) + plant_offset(contact, keyed, fused_joints, low, high, foot_weight)
    if floor:
        above_floor(out, keyed)
    return out.reshape(trans.shape)


def _support(contact, low, high, foot_weight):
    """One frame's (supporting foot 0 | 1, its fusion weight): fused_velocity's argmax and weight."""
    left, right = (float(c) for c in np.asarray(contact).reshape(2))
    side = 1 if right > left else 0
    return side, foot_weight * min(max(((right if side else left) - low) / (high - low), 0.0), 1.0)


def integrate(velocity, fps, start):
    """Positions (T,3): p[0] = start, p[t] = p[t-1] + velocity[t] / fps."""
    v = np.asarray(velocity, dtype=np.float64).copy()
    if not len(v):
        return v
    v[0] = 0.0
    return np.asarray(start, dtype=np.float64) + np.cumsum(v, axis=0) / fps


def take_translation(contact, velocity, joints, fps, floor=False, low=DEFAULT_LOW, high=DEFAULT_HIGH,
                     foot_weight=DEFAULT_FOOT_WEIGHT, stride_gain=DEFAULT_STRIDE_GAIN):
    """trans (T,3) of a whole take (offline or the online outputs of a whole take)."""
    joints = np.asarray(joints, dtype=np.float64)
    v = fused_velocity(contact, velocity, joints, fps, None, low, high, foot_weight, stride_gain)
    if not floor:
        return integrate(v, fps, start_translation(joints[0]))
    tracker = RootTracker(fps, floor=True, low=low, high=high, foot_weight=foot_weight, stride_gain=stride_gain)
    return np.stack([tracker.step(c, vv, j) for c, vv, j in zip(contact, velocity, joints)]) if len(v) else v


class RootTracker:
    """The same fusion one frame at a time (live): step(contact (2,), velocity (3,), joints (24,3)) ->
    trans (3,). With floor=True the height never lets a foot joint sink below the floor, and the
    clamped height is what the next frame continues from."""

    def __init__(self, fps, floor=False, low=DEFAULT_LOW, high=DEFAULT_HIGH, foot_weight=DEFAULT_FOOT_WEIGHT,
                 stride_gain=DEFAULT_STRIDE_GAIN):
        self.fps, self.floor, self.low, self.high = float(fps), bool(floor), low, high
        self.foot_weight, self.stride_gain = foot_weight, stride_gain
        self.reset()

    def reset(self):
        self.position = None
        self.prev_joints = None
        self.origin = None  # (3,) or None: where the first frame's x, z start (a live stream restarting)

    def step(self, contact, velocity, joints):
        joints = np.asarray(joints, dtype=np.float64)
        if self.position is None:
            pos = start_translation(joints)
            if self.origin is not None:
                pos[[0, 2]] = np.asarray(self.origin, dtype=np.float64)[[0, 2]]
        else:   # fused_velocity of one frame, on Python floats
            side, w = _support(contact, self.low, self.high, self.foot_weight)
            foot, fps, gain = FOOT_JOINTS[side], self.fps, w * self.stride_gain
            now, before = joints[foot].tolist(), self.prev_joints[foot].tolist()
            v = [gain * (-(n - b) * fps) + (1.0 - w) * u
                 for n, b, u in zip(now, before, np.asarray(velocity, dtype=np.float64).reshape(3).tolist())]
            pos = self.position + np.array(v) / fps
        if self.floor:
            above_floor(pos, joints)
        self.position, self.prev_joints = pos, joints
        return pos.copy()
