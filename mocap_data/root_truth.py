"""Ground truth for root translation from a clip's world joint positions (corpus `joints` (T,24,3)).

- Root velocity (T,3) m/s: v[t] = (p[t] - p[t-1]) * fps of the pelvis, v[0] = 0 (the convention of
  gaip_blender.root_motion.integrate).
- Foot contact (T,2) bool, left and right: the foot joint (toe base, root_motion.FOOT_JOINTS) moves
  slower than CONTACT_SPEED and lies within CONTACT_HEIGHT of the local floor. The local floor at
  frame t is the lowest ankle/foot joint within FLOOR_WINDOW_S seconds either side, so a clip whose
  floor sits at another height (each source has its own), a staircase or a step up keeps its contacts;
  a foot in the air for longer than the window (a long swing on a bar) loses its floor with it.
"""
import numpy as np

from gaip_mocap.gaip_blender.root_motion import FOOT_JOINTS, LOWEST_JOINTS

CONTACT_SPEED = 0.5       # m/s (0.008 m a frame at 60 fps)
CONTACT_HEIGHT = 0.12     # m above the local floor
FLOOR_WINDOW_S = 1.0


def root_positions(joints):
    return np.asarray(joints, dtype=np.float64)[:, 0]


def root_velocity(joints, fps):
    p = root_positions(joints)
    v = np.zeros_like(p)
    v[1:] = np.diff(p, axis=0) * fps
    return v


def local_floor(joints, fps, window_s=FLOOR_WINDOW_S):
    """(T,) the lowest ankle/foot height within window_s seconds of each frame."""
    low = np.asarray(joints, dtype=np.float64)[:, list(LOWEST_JOINTS), 1].min(axis=1)
    r = max(1, int(round(window_s * fps)))
    padded = np.pad(low, r, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * r + 1)
    return windows.min(axis=1)


def foot_speed(joints, fps):
    """(T,2) speed (m/s) of the two foot joints, backward differences (frame 0 copies frame 1)."""
    feet = np.asarray(joints, dtype=np.float64)[:, list(FOOT_JOINTS)]
    s = np.zeros(feet.shape[:2])
    if len(feet) > 1:
        s[1:] = np.linalg.norm(np.diff(feet, axis=0), axis=-1) * fps
        s[0] = s[1]
    return s


def foot_contacts(joints, fps, speed=CONTACT_SPEED, height=CONTACT_HEIGHT, window_s=FLOOR_WINDOW_S):
    """(T,2) bool ground-truth contacts of the left and right foot."""
    joints = np.asarray(joints, dtype=np.float64)
    floor = local_floor(joints, fps, window_s)
    h = joints[:, list(FOOT_JOINTS), 1] - floor[:, None]
    return (foot_speed(joints, fps) < speed) & (h < height)


def planted_truth(joints, fps):
    """(T,3) pelvis trajectory of the root fusion (gaip_blender.root_motion, foot_weight 1) fed with the
    ground truth itself: its own foot contacts, its root-relative joints and, where no foot is down, its
    true root velocity. Its drift against the truth is the part a planted-foot estimate cannot remove:
    the mocap's feet move during what the contact rule calls contact (rolling, sliding, retargeting)."""
    from gaip_mocap.gaip_blender.root_motion import fused_velocity, integrate
    joints = np.asarray(joints, dtype=np.float64)
    contact = foot_contacts(joints, fps).astype(np.float64)
    rel = joints - joints[:, :1]
    v = fused_velocity(contact, root_velocity(joints, fps), rel, fps, foot_weight=1.0)
    return integrate(v, fps, joints[0, 0])
