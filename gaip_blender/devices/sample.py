"""The sample every decoder emits, plus the unit and gravity conventions shared by the protocols.

A sample is what one sensor reported at one instant, already in SI units:
- `quat` (w, x, y, z): rotation of the sensor frame into the sensor's *IMU world frame*
  (v_world = R(quat) @ v_sensor). Every supported protocol uses a z-up IMU world frame with an
  arbitrary heading (HiPNUC's North-West-Up is one, heading north); calibration
  (gaip_blender.calibration) maps it to the SMPL frame.
- `acc`: *free* acceleration in that IMU world frame, m/s^2, gravity removed
  (acc = R(quat) @ f_sensor - g * z, where f_sensor is what the accelerometer reads: +g up at rest).
- `t_arrival`: host clock (time.perf_counter, seconds) when the bytes that completed the sample
  were read from the port. This is the timestamp the rig works with.
- `t_device`: the device's own clock in seconds (unwrapped), NaN where the protocol has none.
"""
from typing import NamedTuple

import numpy as np

from ..rotations import quat_to_matrix

STANDARD_GRAVITY = 9.80665  # m/s^2
UP = np.array([0.0, 0.0, 1.0])  # the IMU world frame's up axis for every supported protocol


class Sample(NamedTuple):
    sensor: int          # protocol sensor id in a decoder; the rig slot after the reader maps it
    t_arrival: float
    quat: np.ndarray     # (4,) float64 wxyz
    acc: np.ndarray      # (3,) float64 free acceleration, IMU world frame, m/s^2
    t_device: float = float("nan")


class DecoderStats:
    """Counters every decoder keeps. Garbage = bytes skipped while looking for a frame."""

    __slots__ = ("frames", "samples", "bad_checksum", "malformed", "garbage_bytes", "unknown", "incomplete")

    def __init__(self):
        self.frames = self.samples = self.bad_checksum = self.malformed = 0
        self.garbage_bytes = self.unknown = self.incomplete = 0

    def as_dict(self):
        return {k: getattr(self, k) for k in self.__slots__}


def free_acceleration(quat, f_sensor):
    """Specific force in the sensor frame (m/s^2, gravity included) -> free acceleration, z-up world.

    One sample at a time in plain floats (decoders call it per sample; numpy's per-call overhead
    would dominate): v' = v + 2w (u x v) + 2 u x (u x v) for the unit quaternion (w, u).
    """
    w, x, y, z = (float(c) for c in quat)
    vx, vy, vz = (float(c) for c in f_sensor)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ex, ey, ez = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return np.array([vx + 2 * (w * cx + ex), vy + 2 * (w * cy + ey), vz + 2 * (w * cz + ez) - STANDARD_GRAVITY])


def specific_force(quat, acc_free):
    """Inverse of free_acceleration: what the accelerometer reads in the sensor frame (m/s^2)."""
    return quat_to_matrix(quat).T @ (np.asarray(acc_free, dtype=np.float64) + STANDARD_GRAVITY * UP)
