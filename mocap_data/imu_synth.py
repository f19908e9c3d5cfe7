"""Six virtual IMUs from SMPL motion (docs/references.md#imu-placement, #imu-synthesis), TransPose order.

Orientation of sensor i = global rotation of joint IMU_JOINTS[i]. Free acceleration (world frame,
gravity removed, m/s^2) = second difference of a site fixed on that bone:
a_t = (p_{t-n} + p_{t+n} - 2 p_t) fps^2 / n^2 with n = 4, n = 1 for the frames within 4 of an end,
and the first/last frame copied from their neighbour.
Optional sensor realism lives in imu_realism.py.
"""
import numpy as np

from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, REST_OFFSETS

from .imu_kinematics import ACC_N, free_acceleration, sensor_sites, site_offsets  # noqa: F401 (re-exported)
from .imu_realism import apply_realism


def synthesize_from_fk(global_rots, positions, fps, rng=None, realism=None, offsets=REST_OFFSETS):
    """IMUs from FK results: global_rots (T,24,3,3), positions (T,24,3) -> (ori (T,6,3,3), acc (T,6,3))."""
    global_rots = np.asarray(global_rots, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64)
    ori = global_rots[:, list(IMU_JOINTS)].copy()
    if realism is None or not realism.active():
        return ori, free_acceleration(sensor_sites(global_rots, positions, offsets), fps)
    return apply_realism(global_rots, positions, fps, realism, rng, offsets)


def synthesize(motion, rng=None, realism=None, offsets=REST_OFFSETS):
    """SmplMotion-like (local_rots, trans, fps) -> (ori (T,6,3,3), acc (T,6,3)) in the SMPL world frame.

    rng: numpy Generator or int seed, used only by realism (imu_realism.Realism).
    """
    glob, pos = forward_kinematics(motion.local_rots, motion.trans, offsets=offsets)
    return synthesize_from_fk(glob, pos, motion.fps, rng=rng, realism=realism, offsets=offsets)
