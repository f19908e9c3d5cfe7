"""Foot lock: a foot that the translation graph says is on the ground stays where it landed (numpy).

The root fusion (root_motion) can plant only one foot, the supporting one, and only by the fusion's
foot_weight. The other foot in double support, and the share the weight leaves, move with the pose's
error: that is the foot skating left after the root is fused. The lock fixes it in the legs:
- a foot whose contact probability reaches `on` locks at its world position of that frame, easing onto
  it over `ease_frames`;
- while locked, a two-bone IK of hip and knee puts the foot joint (toe base, root_motion.FOOT_JOINTS)
  on that spot every frame. The knee only flexes; the ankle keeps its world orientation unless the spot
  is past the straightened leg, when the foot rolls about the toe base (the heel lifts) just enough;
- it releases when the probability falls under `off`, or when the pose's own foot has moved more than
  `max_slide` metres from the spot (a contact that was wrong), easing back to the pose over
  `release_frames`. The eases are smoothstep, so the foot's velocity never steps.

The decision uses only the current frame and the past, so a take locks exactly as a live stream does
(`lock_take` == `StreamLock` frame by frame). Nothing moves the root, the pelvis or the upper body.
Method and sources: docs/references.md#root-translation ("Foot lock").
"""
import math

import numpy as np

from . import frame_math as fm
from .fk import REST_OFFSET_ROWS
from .skeleton import REST_OFFSETS

LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))  # (hip, knee, ankle, foot) of the left and the right leg
DEFAULT_ON, DEFAULT_OFF = 0.9, 0.5
# chosen on the selection splits (val, HDM05 actor bd): the smallest angle cost with foot skating <= 2
# cm/s on both (docs/results.md, "Foot lock and the stride gain")
DEFAULT_MAX_SLIDE = 0.1   # metres
DEFAULT_RELEASE = 4       # frames to ease a released foot back to the pose
DEFAULT_EASE = 2          # frames to ease a landing foot onto its spot
_OFF = np.asarray(REST_OFFSETS, np.float64)


def check_thresholds(on, off):
    if not 0.0 <= off < on <= 1.0:
        raise ValueError(f"foot lock needs 0 <= off < on <= 1, got on={on}, off={off}")


_J = np.array(LEGS)  # (2,4) joint indices per leg


def _mv(m, v):
    return (m @ v[..., None])[..., 0]


def _chains(pose, rows, legs):
    """pose (N,24,3,3), rows and legs (M,) -> globals (G_pelvis, G_hip, G_knee, G_ankle) (M,3,3) each and
    root-relative world-oriented positions (hip, knee, ankle, foot) (M,3) each, one leg a row."""
    hip, knee, ankle, foot = (_J[legs, k] for k in range(4))
    g0 = pose[rows, 0]
    gh = g0 @ pose[rows, hip]
    gk = gh @ pose[rows, knee]
    ga = gk @ pose[rows, ankle]
    ph = _mv(g0, _OFF[hip])
    pk = ph + _mv(gh, _OFF[knee])
    pa = pk + _mv(gk, _OFF[ankle])
    pf = pa + _mv(ga, _OFF[foot])
    return (g0, gh, gk, ga), (ph, pk, pa, pf)


def leg_chain(pose, leg):
    """_chains of one leg over every frame of pose (N,24,3,3)."""
    n = len(pose)
    return _chains(pose, np.arange(n), np.full(n, leg))


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12), n[..., 0]


def _rodrigues(axis, angle):
    """(M,3,3) rotations by angle (M,) about unit axes (M,3): c I + s [k]x + (1 - c) k k^T. The same map as
    rotations.axis_angle_to_matrix, from the unit axis and the angle the IK already has: about half its cost
    on the two rows a live frame has."""
    c, s = np.cos(angle), np.sin(angle)
    out = (1.0 - c)[:, None, None] * axis[:, :, None] * axis[:, None, :]
    for i in range(3):
        out[:, i, i] += c
    x, y, z = (s * axis[:, i] for i in range(3))
    out[:, 0, 1] -= z
    out[:, 0, 2] += y
    out[:, 1, 0] += z
    out[:, 1, 2] -= x
    out[:, 2, 0] -= y
    out[:, 2, 1] += x
    return out


def _rotation_between(a, b):
    """(M,3,3) minimal rotations taking directions a to b (M,3)."""
    ua, _ = _unit(a)
    ub, _ = _unit(b)
    axis, s = _unit(_cross(ua, ub))
    return _rodrigues(axis, np.arctan2(s, _dot(ua, ub)))


def _dot(a, b):
    return (a * b).sum(axis=-1)


def _cross(a, b):
    """Row-wise cross product of (M,3) arrays (np.cross is several times slower on a few rows)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _hinge_terms(u, v, n):
    """|u + R(angle) v|^2 = |u|^2 + |v|^2 + 2 (p cos + q sin + c) for a turn of v about unit axes n."""
    un, nv = _dot(u, n), _dot(n, v)
    return _dot(u, v) - un * nv, _dot(u, _cross(n, v)), un * nv


def _hinge_angle(terms, uu_vv, d):
    """(M,) the angle about the hinge of `terms` (_hinge_terms(u, v, n)) that makes |u + R(angle) v| = d
    (uu_vv = |u|^2 + |v|^2; as close as the hinge allows out of reach). Of the two solutions, phi +- alpha
    around the straightest turn phi, it takes the flexed one, phi + alpha (a positive turn about SMPL's
    knee x axis flexes): the lock never bends a knee backwards, and a pose that did comes out flexed."""
    p, q, c = terms
    want = 0.5 * (d * d - uu_vv) - c
    m = np.maximum(np.hypot(p, q), 1e-12)
    phi, alpha = np.arctan2(q, p), np.arccos(np.clip(want / m, -1.0, 1.0))
    return (phi + alpha + np.pi) % (2 * np.pi) - np.pi


def _hinge_reach(terms, uu_vv):
    """(M,) the longest |u + R(angle) v| the hinge of `terms` allows."""
    p, q, c = terms
    return np.sqrt(np.maximum(uu_vv + 2.0 * (np.hypot(p, q) + c), 0.0))


def _roll(foot_target, heel, hip, longest):
    """(M,3,3) rotations of the foot about its toe-base spot that bring the ankle (foot_target + heel,
    heel = ankle - foot) to `longest` from the hip: the heel lifts, as at the end of a stance, by the least
    angle that does it (turned all the way towards the hip when even that is short). Turning the heel by
    t towards w = hip - foot gives |ankle - hip|^2 = |w|^2 + |heel|^2 - 2 |w| |heel| cos(angle0 - t)."""
    to_hip = hip - foot_target
    axis, s = _unit(_cross(heel, to_hip))
    w, h = np.linalg.norm(to_hip, axis=-1), np.linalg.norm(heel, axis=-1)
    start = np.arctan2(s, _dot(heel, to_hip))
    cos = np.clip((w * w + h * h - longest * longest) / np.maximum(2 * w * h, 1e-12), -1.0, 1.0)
    return _rodrigues(axis, np.clip(start - np.arccos(cos), 0.0, start))


def _reach_rows(pose, rows, legs, foot_target, chain=None):
    """Two-bone IK in place on pose (N,24,3,3) float64: for each (row, leg), turn hip and knee so the foot
    joint lands on foot_target (M,3) (root-relative, world-oriented). The knee only flexes about its
    parent's x axis (SMPL's flexion axis), so it never swings sideways; then the hip turns the leg onto
    the target. The ankle keeps its world orientation, unless the target is further than the straightened
    leg reaches: then the foot rolls about the toe base (the heel lifts) just enough."""
    if not len(rows):
        return
    hip, knee, ankle = (_J[legs, k] for k in range(3))
    (g0, gh, gk, ga), (ph, pk, pa, pf) = _chains(pose, rows, legs) if chain is None else chain
    axis = gh[:, :, 0]
    thigh, shin = pk - ph, pa - pk
    terms, uu_vv = _hinge_terms(thigh, shin, axis), _dot(thigh, thigh) + _dot(shin, shin)
    longest = _hinge_reach(terms, uu_vv) * (1.0 - 1e-9)
    heel = pa - pf
    far = np.linalg.norm(foot_target + heel - ph, axis=-1) > longest
    if far.any():
        turn = _roll(foot_target[far], heel[far], ph[far], longest[far])
        ga[far] = turn @ ga[far]
        heel[far] = _mv(turn, heel[far])
    ankle_target = foot_target + heel
    bend = _rodrigues(axis, _hinge_angle(terms, uu_vv, np.linalg.norm(ankle_target - ph, axis=-1)))
    swing = _rotation_between(pk + _mv(bend, shin) - ph, ankle_target - ph)   # about the hip, world frame
    gh_new = swing @ gh
    gk_new = swing @ bend @ gk
    pose[rows, hip] = np.swapaxes(g0, -1, -2) @ gh_new
    pose[rows, knee] = np.swapaxes(gh_new, -1, -2) @ gk_new
    pose[rows, ankle] = np.swapaxes(gk_new, -1, -2) @ ga


def reach(pose, leg, foot_target, rows):
    """_reach_rows for one leg on the frames `rows`."""
    rows = np.asarray(rows)
    _reach_rows(pose, rows, np.full(len(rows), leg), np.asarray(foot_target, np.float64))


def _ease(x):
    """smoothstep: 0 -> 1 with zero slope at both ends, so a blend through it never steps the velocity."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class LockState:
    """Per foot: free, locking (easing onto the spot), locked, or releasing (easing back to the pose).

    A foot's target is spot + (free - spot) * weight, the weight easing 1 -> 0 over `ease_frames` after a
    lock and 0 -> 1 over `release_frames` after a release: the foot's position and velocity stay continuous
    (a locked foot stands still, so it leaves and lands with zero speed)."""

    def __init__(self, on=DEFAULT_ON, off=DEFAULT_OFF, max_slide=DEFAULT_MAX_SLIDE, release_frames=DEFAULT_RELEASE,
                 ease_frames=DEFAULT_EASE):
        check_thresholds(on, off)
        self.on, self.off, self.max_slide = float(on), float(off), float(max_slide)
        self.release_frames, self.ease_frames = max(int(release_frames), 0), max(int(ease_frames), 0)
        self.reset()

    def reset(self):
        self.locked = [False, False]  # locking or locked
        self.spot = [None, None]      # where a locked foot stays (world)
        self.age = [0, 0]             # frames since the last lock or release
        self.slid = [False, False]    # the last release was a slide, not a lift: no new lock until it has eased out
        self.shown = [None, None]     # the foot's target on the last frame

    def _weight(self, f):
        """The free pose's share of the target for foot f at its current age."""
        if self.locked[f]:
            return 1.0 - _ease((self.age[f] + 1) / (self.ease_frames + 1))
        return _ease((self.age[f] + 1) / (self.release_frames + 1))

    def step(self, free_feet, contact):
        """free_feet (2,3) world positions of the feet as posed, contact (2,) -> (targets (2,3), active (2,)).
        One frame of two feet: Python floats (gaip_blender.frame_math), as cheap for a take's loop as live."""
        feet = [tuple(f) for f in np.asarray(free_feet, dtype=np.float64).tolist()]
        targets, active = list(feet), [False, False]
        for f in range(2):
            free, p = feet[f], float(contact[f])
            if self.locked[f]:
                slid = fm.norm(fm.sub(free, self.spot[f])) > self.max_slide
                if p < self.off or slid:
                    # ease out from where the foot was last shown (a lock still easing in is not on its spot yet)
                    self.locked[f], self.slid[f], self.age[f], self.spot[f] = False, bool(slid), 0, self.shown[f]
            elif self.spot[f] is not None and p >= self.on and not self.slid[f]:
                # landing again while still easing out: lock where the foot is now, no jump
                w = self._weight(f)
                self.spot[f], self.locked[f], self.age[f] = _between(self.spot[f], free, w), True, self.ease_frames
            elif self.spot[f] is None and p >= self.on:
                self.spot[f], self.locked[f], self.age[f] = free, True, 0
            if self.spot[f] is None:
                continue
            w = self._weight(f)
            targets[f], active[f] = _between(self.spot[f], free, w), w < 1.0
            self.shown[f] = targets[f]
            self.age[f] += 1
            if not self.locked[f] and self.age[f] > self.release_frames:
                self.spot[f], self.slid[f] = None, False   # eased out: free again
        return np.array(targets), np.array(active)


def _between(spot, free, w):
    """spot + (free - spot) * w."""
    return fm.add(spot, fm.scale(fm.sub(free, spot), w))


def _pelvis(trans):
    return _OFF[0] + np.asarray(trans, np.float64).reshape(-1, 3)


def _apply(pose, trans, targets, active, chain=None):
    """IK every active foot to its world target; pose (N,24,3,3) float64 is changed in place. chain: the
    _chains of every (row, leg) of pose, row-major, when already computed."""
    rows, legs = np.nonzero(active)
    if chain is not None:
        pick = 2 * rows + legs
        chain = tuple(tuple(a[pick] for a in part) for part in chain)
    _reach_rows(pose, rows, legs, targets[rows, legs] - _pelvis(trans)[rows], chain)


def _all_chains(pose):
    n = len(pose)
    return _chains(pose, np.repeat(np.arange(n), 2), np.tile([0, 1], n))


def free_feet_world(pose, trans, chain=None):
    """(N,2,3) world positions of the two foot joints of pose (N,24,3,3) with SMPL trans (N,3)."""
    chain = _all_chains(pose) if chain is None else chain
    return chain[1][3].reshape(len(pose), 2, 3) + _pelvis(trans)[:, None]


def lock_take(pose, trans, contact, **settings):
    """A whole take: pose (T,24,3,3), trans (T,3), contact (T,2) -> the locked pose (T,24,3,3), the dtype
    given; `pose` itself when no foot ever locks. `settings`: LockState's on, off, max_slide,
    release_frames, ease_frames."""
    state = LockState(**settings)
    if not len(pose) or not (np.asarray(contact) >= state.on).any():
        return pose
    out = np.array(pose, dtype=np.float64)
    chain = _all_chains(out)
    feet = free_feet_world(out, trans, chain)
    targets = np.empty_like(feet)
    active = np.zeros(feet.shape[:2], bool)
    for t in range(len(out)):
        targets[t], active[t] = state.step(feet[t], contact[t])
    _apply(out, trans, targets, active, chain)
    return out.astype(np.asarray(pose).dtype, copy=False)


class StreamLock:
    """The same lock one frame at a time (live): step(pose_t (24,3,3), trans_t (3,), contact_t (2,))."""

    def __init__(self, **settings):
        self.state = LockState(**settings)

    def reset(self):
        self.state.reset()

    def step(self, pose_t, trans_t, contact_t):
        """-> the locked pose (24,3,3), the dtype given; `pose_t` itself when no foot is held."""
        rows = np.asarray(pose_t, dtype=np.float64).tolist()
        pelvis = fm.add(REST_OFFSET_ROWS[0], tuple(float(x) for x in np.asarray(trans_t).reshape(3)))
        chains = [_frame_chain(rows, leg) for leg in (0, 1)]
        targets, active = self.state.step([fm.add(c[1][3], pelvis) for c in chains], contact_t)
        if not active.any():
            return pose_t
        out = np.array(pose_t, dtype=np.float64)
        for leg in np.flatnonzero(active):
            hip, knee, ankle, _ = LEGS[leg]
            out[hip], out[knee], out[ankle] = _reach_frame(chains[leg], fm.sub(tuple(targets[leg].tolist()), pelvis))
        return out.astype(np.asarray(pose_t).dtype, copy=False)


# -- one frame (the live path): _chains and _reach_rows on Python floats ---------------------------------
def _frame_chain(rows, leg):
    """_chains of one leg of one frame; rows: the pose's 24 local rotations as nested lists."""
    hip, knee, ankle, foot = LEGS[leg]
    g0 = rows[0]
    gh = fm.mm(g0, rows[hip])
    gk = fm.mm(gh, rows[knee])
    ga = fm.mm(gk, rows[ankle])
    ph = fm.mv(g0, REST_OFFSET_ROWS[hip])
    pk = fm.add(ph, fm.mv(gh, REST_OFFSET_ROWS[knee]))
    pa = fm.add(pk, fm.mv(gk, REST_OFFSET_ROWS[ankle]))
    pf = fm.add(pa, fm.mv(ga, REST_OFFSET_ROWS[foot]))
    return (g0, gh, gk, ga), (ph, pk, pa, pf)


def _reach_frame(chain, foot_target):
    """_reach_rows for one leg of one frame -> the new local rotations of its hip, knee and ankle."""
    (g0, gh, gk, ga), (ph, pk, pa, pf) = chain
    axis = fm.column(gh, 0)
    thigh, shin = fm.sub(pk, ph), fm.sub(pa, pk)
    un, nv = fm.dot(thigh, axis), fm.dot(axis, shin)
    p, q, c = fm.dot(thigh, shin) - un * nv, fm.dot(thigh, fm.cross(axis, shin)), un * nv
    uu_vv = fm.dot(thigh, thigh) + fm.dot(shin, shin)
    longest = math.sqrt(max(uu_vv + 2.0 * (math.hypot(p, q) + c), 0.0)) * (1.0 - 1e-9)
    heel = fm.sub(pa, pf)
    if fm.norm(fm.sub(fm.add(foot_target, heel), ph)) > longest:
        turn = _roll_frame(foot_target, heel, ph, longest)
        ga, heel = fm.mm(turn, ga), fm.mv(turn, heel)
    ankle_target = fm.add(foot_target, heel)
    d = fm.norm(fm.sub(ankle_target, ph))
    want = 0.5 * (d * d - uu_vv) - c
    angle = math.atan2(q, p) + math.acos(fm.clip(want / max(math.hypot(p, q), 1e-12), -1.0, 1.0))
    bend = fm.rodrigues(axis, (angle + math.pi) % (2 * math.pi) - math.pi)
    swing = fm.rotation_between(fm.sub(fm.add(pk, fm.mv(bend, shin)), ph), fm.sub(ankle_target, ph))
    gh_new = fm.mm(swing, gh)
    gk_new = fm.mm(fm.mm(swing, bend), gk)
    return fm.mtm(g0, gh_new), fm.mtm(gh_new, gk_new), fm.mtm(gk_new, ga)


def _roll_frame(foot_target, heel, hip, longest):
    """_roll for one leg of one frame."""
    to_hip = fm.sub(hip, foot_target)
    axis, s = fm.unit(fm.cross(heel, to_hip))
    w, h = fm.norm(to_hip), fm.norm(heel)
    start = math.atan2(s, fm.dot(heel, to_hip))
    cos = fm.clip((w * w + h * h - longest * longest) / max(2 * w * h, 1e-12), -1.0, 1.0)
    return fm.rodrigues(axis, fm.clip(start - math.acos(cos), 0.0, start))
