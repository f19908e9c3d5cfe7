"""WitMotion WT901 family: one sensor per port, 11-byte frames (WitMotion's protocol manual).

Frame: 0x55, type, four int16 little-endian values, checksum = low byte of the sum of the first
10 bytes. Types decoded here:
- 0x51 acceleration  ax, ay, az (/32768*16 g, sensor frame, gravity included), temperature
- 0x52 angular rate  wx, wy, wz (/32768*2000 deg/s), voltage
- 0x53 angles        roll, pitch, yaw (/32768*180 deg), version
- 0x59 quaternion    q0..q3 (/32768)
- 0x5F register read reply: four 16-bit registers (the answer to a read command), kept in
  `register_reply`, never part of an output cycle
Other valid types (0x50 time, 0x54 magnetometer, ...) are counted as frames and ignored.

Orientation: a sample is emitted on every 0x59 frame together with the 0x51 acceleration of the
same output cycle; an orientation frame whose acceleration frame was lost (garbage, bad checksum)
is dropped and counted `incomplete`. The sensor sends each cycle's frames once, in a fixed order,
so a frame type that repeats since the last 0x59 means a new cycle has begun: an acceleration
from before it is stale and is never paired (that happens when one cycle's 0x59 and the next
one's 0x51 are both lost). A port configured to send only 0x51 and 0x59 gives no such evidence.
A port that sends 0x53 but no 0x59 (quaternion output disabled in the sensor's RSW register)
falls back, after ANGLE_ONLY_AFTER angle frames without a quaternion, to emitting on 0x53 with
R = Rz(yaw) Ry(pitch) Rx(roll). Nothing is emitted before the first 0x51.

Quaternion scalar position (sources disagree): WitMotion's manual names the values Q0..Q3 and
treats Q0 as the scalar, so the default is w-first. With `quat_order="auto"` (default) the decoder
also checks the data: while 0x53 angles arrive next to 0x59 quaternions it compares both readings
of the quaternion (Q0 scalar vs Q3 scalar) with the angles, and after 3 agreeing frames (one
reading within 5 deg, the other beyond 10 deg) it locks the order that matches. `quat_order_source`
says whether the order came from the data or the default.

IMU world frame: z up (the accelerometer reads +1 g on z lying flat), heading arbitrary.

Config writes are `FF AA reg LL HH` (value little-endian). Newer firmware needs the unlock
command first and a save afterwards; both are from WitMotion's manual, not verified on hardware.
"""
import struct

import numpy as np

from ..rotations import euler_to_matrix, geodesic_angle, matrix_to_quat, quat_to_matrix
from .sample import STANDARD_GRAVITY, DecoderStats, Sample, free_acceleration

HEADER = 0x55
FRAME_LEN = 11
TYPE_TIME, TYPE_ACC, TYPE_GYRO, TYPE_ANGLE, TYPE_MAG, TYPE_QUAT = 0x50, 0x51, 0x52, 0x53, 0x54, 0x59
TYPE_READ_REPLY = 0x5F
KNOWN_TYPES = frozenset(range(0x50, 0x5B)) | {TYPE_READ_REPLY}
ACC_RANGE_G = 16.0
GYRO_RANGE_DPS = 2000.0
ANGLE_RANGE_DEG = 180.0

REG_SAVE, REG_RATE, REG_BAUD = 0x00, 0x03, 0x04
RATE_CODES = {10: 0x06, 100: 0x09, 200: 0x0B}   # output rate Hz -> register value
BAUD_CODES = {115200: 0x06}
UNLOCK = bytes([0xFF, 0xAA, 0x69, 0x88, 0xB5])


def checksum(frame10):
    return sum(frame10) & 0xFF


def encode_frame(kind, values):
    """One 11-byte frame from four int16 values (clipped to the int16 range)."""
    vals = [int(max(-32768, min(32767, round(v)))) for v in values]
    body = bytes([HEADER, kind]) + struct.pack("<4h", *vals)
    return body + bytes([checksum(body)])


def config_command(reg, value):
    """`FF AA reg LL HH`: write a 16-bit register value."""
    return bytes([0xFF, 0xAA, reg & 0xFF, value & 0xFF, (value >> 8) & 0xFF])


def rate_commands(hz):
    """Unlock, set the output rate, save. Raises ValueError for a rate the sensor has no code for."""
    if hz not in RATE_CODES:
        raise ValueError(f"WitMotion output rate {hz} Hz has no known register code; use one of {sorted(RATE_CODES)}")
    return UNLOCK + config_command(REG_RATE, RATE_CODES[hz]) + config_command(REG_SAVE, 0)


def parse_config_commands(data):
    """Inverse of config_command for a byte string: list of (reg, value); other bytes skipped."""
    out, i = [], 0
    while True:
        i = data.find(b"\xff\xaa", i)
        if i < 0 or len(data) - i < 5:
            return out
        out.append((data[i + 2], data[i + 3] | (data[i + 4] << 8)))
        i += 5


def euler_zyx_to_matrix(roll, pitch, yaw):
    """WitMotion angles (radians) -> R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return euler_to_matrix(np.array([yaw, pitch, roll]), "ZYX")


def matrix_to_euler_zyx(m):
    """Inverse of euler_zyx_to_matrix: (roll, pitch, yaw) radians, pitch in [-pi/2, pi/2]."""
    pitch = np.arcsin(np.clip(-m[2, 0], -1.0, 1.0))
    roll = np.arctan2(m[2, 1], m[2, 2])
    yaw = np.arctan2(m[1, 0], m[0, 0])
    return roll, pitch, yaw


def encode_sample(quat, f_sensor, gyro_dps=(0.0, 0.0, 0.0), quat_order="wxyz", angles=True):
    """Bytes a WT901 sends for one instant: 0x51, 0x52, [0x53], 0x59.

    quat: wxyz sensor -> IMU world; f_sensor: accelerometer reading m/s^2 (gravity included).
    quat_order "xyzw" writes the scalar last (to exercise the decoder's detection).
    """
    acc_raw = np.asarray(f_sensor, dtype=np.float64) / STANDARD_GRAVITY / ACC_RANGE_G * 32768
    gyro_raw = np.asarray(gyro_dps, dtype=np.float64) / GYRO_RANGE_DPS * 32768
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q)
    out = encode_frame(TYPE_ACC, [*acc_raw, 2500]) + encode_frame(TYPE_GYRO, [*gyro_raw, 330])
    if angles:
        ang = np.degrees(matrix_to_euler_zyx(quat_to_matrix(q))) / ANGLE_RANGE_DEG * 32768
        out += encode_frame(TYPE_ANGLE, [*ang, 0])
    qq = q if quat_order == "wxyz" else np.array([q[1], q[2], q[3], q[0]])
    return out + encode_frame(TYPE_QUAT, qq * 32767)


class WitMotionDecoder:
    """Incremental decoder: feed(bytes, t_arrival) -> list[Sample] (sensor id 0)."""

    VOTES_TO_LOCK = 3
    ANGLE_ONLY_AFTER = 3

    def __init__(self, quat_order="auto"):
        if quat_order not in ("auto", "wxyz", "xyzw"):
            raise ValueError(f"quat_order must be auto, wxyz or xyzw, not {quat_order!r}")
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._detect = quat_order == "auto"
        self.quat_order = "wxyz" if quat_order == "auto" else quat_order
        self.quat_order_source = "default" if quat_order == "auto" else "configured"
        self._votes = {"wxyz": 0, "xyzw": 0}
        self._acc = None        # specific force, sensor frame, m/s^2
        self._acc_fresh = False # an 0x51 arrived since the last orientation frame
        self._angles = None     # (roll, pitch, yaw) radians, newest
        self._angles_fresh = False
        self.gyro_dps = None
        self._saw_quat = False
        self._angles_without_quat = 0
        self._cycle = set()     # frame types seen since the last 0x59
        self.register_reply = None  # the newest 0x5F reply: four registers, unsigned

    def reset(self):
        """Forget partial bytes and the newest readings (a reconnect); keep counters and order."""
        self._buf.clear()
        self._acc = self._angles = self.gyro_dps = None
        self._angles_fresh = self._acc_fresh = False
        self._cycle.clear()

    def feed(self, data, t_arrival):
        buf = self._buf
        buf += data
        out = []
        st = self.stats
        i, n = 0, len(buf)
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                st.garbage_bytes += n - i
                i = n
                break
            st.garbage_bytes += j - i
            i = j
            if n - i < FRAME_LEN:
                break
            kind = buf[i + 1]
            if kind not in KNOWN_TYPES:
                st.garbage_bytes += 1
                i += 1
                continue
            if checksum(buf[i:i + 10]) != buf[i + 10]:
                st.bad_checksum += 1
                st.garbage_bytes += 1
                i += 1
                continue
            vals = struct.unpack_from("<4h", buf, i + 2)
            i += FRAME_LEN
            st.frames += 1
            s = self._handle(kind, vals, t_arrival)
            if s is not None:
                st.samples += 1
                out.append(s)
        del buf[:i]
        return out

    def _handle(self, kind, v, t):
        if kind == TYPE_READ_REPLY:
            self.register_reply = tuple(x & 0xFFFF for x in v)
            return None
        if kind in self._cycle:         # a new output cycle began before this one's 0x59 came
            self._acc_fresh = self._angles_fresh = False
            self._cycle.clear()
        self._cycle.add(kind)
        if kind == TYPE_ACC:
            self._acc = np.array(v[:3], dtype=np.float64) * (ACC_RANGE_G / 32768 * STANDARD_GRAVITY)
            self._acc_fresh = True
        elif kind == TYPE_GYRO:
            self.gyro_dps = np.array(v[:3], dtype=np.float64) * (GYRO_RANGE_DPS / 32768)
        elif kind == TYPE_ANGLE:
            self._angles = np.radians(np.array(v[:3], dtype=np.float64) * (ANGLE_RANGE_DEG / 32768))
            self._angles_fresh = True
            self._angles_without_quat += 1
            if (not self._saw_quat and self._angles_without_quat >= self.ANGLE_ONLY_AFTER
                    and self._take_acc()):
                q = matrix_to_quat(euler_zyx_to_matrix(*self._angles))
                return Sample(0, t, q, free_acceleration(q, self._acc))
        elif kind == TYPE_QUAT:
            self._cycle.clear()
            self._saw_quat = True
            self._angles_without_quat = 0
            raw = np.array(v, dtype=np.float64) / 32768
            if self._detect and self._angles_fresh:
                self._vote(raw)
            self._angles_fresh = False
            q = raw if self.quat_order == "wxyz" else raw[[3, 0, 1, 2]]
            norm = np.linalg.norm(q)
            if norm < 0.5:
                self.stats.malformed += 1
                return None
            q = q / norm
            if self._take_acc():
                return Sample(0, t, q, free_acceleration(q, self._acc))
        else:
            self.stats.unknown += 1
        return None

    def _take_acc(self):
        fresh, self._acc_fresh = self._acc_fresh, False
        if not fresh:
            self.stats.incomplete += 1
        return fresh

    def _vote(self, raw):
        r_angles = euler_zyx_to_matrix(*self._angles)
        err = {order: np.degrees(geodesic_angle(r_angles, quat_to_matrix(q)))
               for order, q in (("wxyz", raw), ("xyzw", raw[[3, 0, 1, 2]]))}
        good = [o for o, e in err.items() if e < 5.0]
        if len(good) == 1 and max(err.values()) > 10.0:
            self._votes[good[0]] += 1
            if self._votes[good[0]] >= self.VOTES_TO_LOCK:
                self.quat_order = good[0]
                self.quat_order_source = "detected"
                self._detect = False
