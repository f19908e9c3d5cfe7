"""GAIP line protocol: ASCII lines from a DIY hub (e.g. ESP32 + six BNO08x). Spec: docs/gaip-line-protocol.md.

    $GAIP,<id>,<t_us>,<qw>,<qx>,<qy>,<qz>,<ax>,<ay>,<az>*<CS>\r\n

quaternion components x 10000 (sensor -> z-up hub world), accelerometer reading in the sensor
frame with gravity, in mm/s^2; t_us = hub clock in microseconds (uint32, wraps); CS = XOR of the
bytes between '$' and '*' as two hex digits. Optional lines: `$GAIPH,<version>,<sensors>,<name>`
(hello) and `$GAIPS,<id>,<code>` (sensor status, 0 = ok). Anything else is skipped.
"""
import numpy as np

from .sample import DecoderStats, Sample, free_acceleration

PROTOCOL_VERSION = 1
MAX_LINE = 100          # bytes from '$' to '\n' inclusive
QUAT_SCALE = 10000
ACC_SCALE = 1000        # mm/s^2 per m/s^2
MAX_ID = 15
STATUS_OK = 0
_HEX = b"0123456789ABCDEFabcdef"


def line_checksum(body):
    cs = 0
    for b in body:
        cs ^= b
    return cs


def encode_line(fields):
    """fields (already strings) -> one complete line as bytes."""
    body = ",".join(fields).encode("ascii")
    return b"$" + body + b"*%02X\r\n" % line_checksum(body)


def encode_sample(sensor_id, t_us, quat, f_sensor):
    """quat wxyz (sensor -> hub world), f_sensor accelerometer m/s^2 (gravity included)."""
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q)
    qi = [str(int(round(v * QUAT_SCALE))) for v in q]
    ai = [str(int(round(v * ACC_SCALE))) for v in f_sensor]
    return encode_line(["GAIP", str(int(sensor_id)), str(int(t_us) & 0xFFFFFFFF), *qi, *ai])


def encode_hello(n_sensors, name="gaip-hub"):
    return encode_line(["GAIPH", str(PROTOCOL_VERSION), str(int(n_sensors)), name])


def encode_status(sensor_id, code):
    return encode_line(["GAIPS", str(int(sensor_id)), str(int(code))])


class GaipLineDecoder:
    """Incremental decoder: feed(bytes, t_arrival) -> list[Sample] (sensor = the line's id)."""

    def __init__(self):
        self.stats = DecoderStats()
        self.hello = None            # (version, sensors, name) from the newest $GAIPH
        self.sensor_status = {}      # id -> code from $GAIPS
        self._buf = bytearray()
        self._last_tus = {}          # id -> (raw uint32, wraps)

    def reset(self):
        self._buf.clear()
        self._last_tus.clear()

    def feed(self, data, t_arrival):
        buf = self._buf
        buf += data
        out = []
        st = self.stats
        i, n = 0, len(buf)
        while True:
            j = buf.find(b"$", i)
            if j < 0:
                st.garbage_bytes += n - i
                i = n
                break
            st.garbage_bytes += j - i
            i = j
            k = buf.find(b"\n", i, i + MAX_LINE)
            if k < 0:
                if n - i >= MAX_LINE:      # no line end where one must be: not a line start
                    st.garbage_bytes += 1
                    i += 1
                    continue
                break                      # wait for more bytes
            inner = buf.find(b"$", i + 1, k)
            if inner >= 0:                 # a truncated line followed by a new one
                st.garbage_bytes += inner - i
                i = inner
                continue
            line = bytes(buf[i + 1:k])
            i = k + 1
            s = self._line(line.rstrip(b"\r"), t_arrival)
            if s is not None:
                st.samples += 1
                out.append(s)
        del buf[:i]
        return out

    def _line(self, line, t):
        st = self.stats
        star = line.rfind(b"*")
        if star < 0 or len(line) - star != 3 or any(c not in _HEX for c in line[star + 1:]):
            st.malformed += 1
            return None
        body = line[:star]
        if line_checksum(body) != int(line[star + 1:], 16):
            st.bad_checksum += 1
            return None
        st.frames += 1
        fields = body.split(b",")
        tag = fields[0]
        try:
            if tag == b"GAIP":
                return self._sample(fields, t)
            if tag == b"GAIPH" and len(fields) == 4:
                self.hello = (int(fields[1]), int(fields[2]), fields[3].decode("ascii", "replace"))
                return None
            if tag == b"GAIPS" and len(fields) == 3:
                self.sensor_status[int(fields[1])] = int(fields[2])
                return None
        except ValueError:
            st.malformed += 1
            return None
        st.unknown += 1
        return None

    def _sample(self, f, t):
        if len(f) != 10:
            raise ValueError("field count")
        sid, tus = int(f[1]), int(f[2])
        if not (0 <= sid <= MAX_ID and 0 <= tus <= 0xFFFFFFFF):
            raise ValueError("range")
        q = np.array([int(v) for v in f[3:7]], dtype=np.float64) / QUAT_SCALE
        norm = np.linalg.norm(q)
        if not 0.9 <= norm <= 1.1:
            raise ValueError("quaternion norm")
        q /= norm
        f_sensor = np.array([int(v) for v in f[7:10]], dtype=np.float64) / ACC_SCALE
        return Sample(sid, t, q, free_acceleration(q, f_sensor), self._unwrap(sid, tus))

    def _unwrap(self, sid, tus):
        prev = self._last_tus.get(sid)
        wraps = 0
        if prev is not None:
            wraps = prev[1] + (1 if tus < prev[0] - 0x80000000 else 0)
        self._last_tus[sid] = (tus, wraps)
        return (tus + wraps * 0x100000000) * 1e-6
