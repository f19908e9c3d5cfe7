"""Where the six sensors sit on the body and what they measure of its motion: sensor sites on the bones,
and free acceleration as a second difference of positions (docs/references.md#imu-synthesis).

a_t = (p_{t-n} + p_{t+n} - 2 p_t) fps^2 / n^2 with n = 4, n = 1 for the frames within 4 of an end,
and the first/last frame copied from their neighbour.
"""
import numpy as np

from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, REST_OFFSETS

ACC_N = 4

# Where each sensor sits on its bone, as (child joint whose offset gives the bone direction,
# fraction along that bone) or a fixed offset in the bone frame (metres). SMPL places the sensors
# on mesh vertices [1961,5424,1176,4662,411,3021]; with no mesh we put them on the bone.
_SITE_ALONG = {0: (20, 0.8), 1: (21, 0.8), 2: (7, 0.15), 3: (8, 0.15)}  # forearms, lower legs
_SITE_FIXED = {4: (0.0, 0.10, 0.05), 5: (0.0, 0.0, 0.0)}  # forehead-ish above the head joint; pelvis


def site_offsets(offsets=REST_OFFSETS):
    """(6,3) position of each sensor site in its bone's frame (relative to the IMU joint)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    out = np.zeros((len(IMU_JOINTS), 3))
    for i, (child, frac) in _SITE_ALONG.items():
        out[i] = frac * offsets[child]
    for i, off in _SITE_FIXED.items():
        out[i] = off
    return out


def sensor_sites(global_rots, positions, offsets=REST_OFFSETS, extra=None):
    """World positions (T,6,3) of the sensor sites; extra (6,3) shifts each site in its bone frame."""
    local = site_offsets(offsets)
    if extra is not None:
        local = local + extra
    joints = list(IMU_JOINTS)
    rot = global_rots[:, joints]
    return positions[:, joints] + np.einsum("tsij,sj->tsi", rot, local)


def free_acceleration(p, fps, n=ACC_N):
    """Second difference of positions p (T,...,3) along time, m/s^2."""
    p = np.asarray(p, dtype=np.float64)
    a = np.zeros_like(p)
    T = p.shape[0]
    if T >= 3:
        a[1:-1] = (p[:-2] + p[2:] - 2 * p[1:-1]) * fps ** 2
        a[0], a[-1] = a[1], a[-2]
    if T > 2 * n:
        a[n:-n] = (p[:-2 * n] + p[2 * n:] - 2 * p[n:-n]) * fps ** 2 / n ** 2
    return a
