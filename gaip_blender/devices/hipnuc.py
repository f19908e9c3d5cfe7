"""HiPNUC HI221 hub: up to 8 wireless nodes over one port, binary frames with a CRC (FACTS §7).
Spec precise enough for firmware: docs/hipnuc-protocol.md.

Frame (all integers little-endian):

    0x5A 0xA5 | len u16 | crc u16 | payload (len bytes)

crc = CRC-16/XMODEM (poly 0x1021, init 0x0000, no reflection, no final xor) over the 4 header
bytes `5A A5 len_lo len_hi` followed by the payload (the crc field itself is skipped). This is the
scheme HiPNUC documents for its serial frames; it is an assumption here, not checked against a
real HI221 (the simulator and the tests use this very function).

Payload: a sequence of tagged records.
- 0x71 quaternions:   0x71, N u8, then N x (node id u8, W X Y Z float32): node sensor -> hub world
- 0x75 accelerations: 0x75, N u8, then N x (node id u8, X Y Z int16 in 0.001 g): accelerometer
  reading in the node's sensor frame, gravity included (+1000 on the axis pointing up at rest)
A record whose declared size overruns the payload is `malformed`; a tag this decoder does not know
has no known length, so parsing of that payload stops there (`unknown`), keeping the records
before it. The record layouts are this project's reading of FACTS §7 and are not verified on
hardware either.

One sample per node per frame that carries both its quaternion and its acceleration (a node with
only one of them counts `incomplete`); `sensor` = node id, no device clock (t_device NaN).

World frame: HiPNUC reports North-West-Up (x north, y west, z up). That is a right-handed z-up
frame, i.e. exactly what `sample` expects from every device: only the heading is fixed to north,
and calibration (heading hold) measures the heading anyway. So quaternions pass through unchanged
and gravity is removed along z, as for WitMotion and the GAIP hub.
"""
import math
import struct

import numpy as np

from .sample import STANDARD_GRAVITY, DecoderStats, Sample, free_acceleration

SYNC = b"\x5a\xa5"
HEADER_LEN = 6
MAX_PAYLOAD = 512           # 8 nodes with both records take 196 bytes; longer is a false start
MAX_NODES = 8
TAG_QUAT, TAG_ACC = 0x71, 0x75
QUAT_ITEM = struct.Struct("<B4f")     # 17 bytes
ACC_ITEM = struct.Struct("<B3h")      # 7 bytes
ACC_LSB_G = 0.001


def _crc_table():
    table = []
    for b in range(256):
        c = b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else c << 1
        table.append(c & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data, crc=0):
    """CRC-16/XMODEM (check value of b"123456789" is 0x31C3)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def frame_crc(header4, payload):
    return crc16(payload, crc16(header4))


def encode_frame(payload):
    payload = bytes(payload)
    if len(payload) > 0xFFFF:
        raise ValueError(f"HiPNUC payload of {len(payload)} bytes does not fit a u16 length")
    head = SYNC + struct.pack("<H", len(payload))
    return head + struct.pack("<H", frame_crc(head, payload)) + payload


def encode_nodes(nodes):
    """nodes: [(node id, quat wxyz sensor -> NWU, f_sensor m/s^2 gravity included)] -> one frame."""
    nodes = list(nodes)
    if len(nodes) > MAX_NODES:
        raise ValueError(f"a HI221 hub carries at most {MAX_NODES} nodes, got {len(nodes)}")
    quat = bytearray([TAG_QUAT, len(nodes)])
    acc = bytearray([TAG_ACC, len(nodes)])
    for nid, q, f in nodes:
        q = np.asarray(q, dtype=np.float64)
        q = q / np.linalg.norm(q)
        quat += QUAT_ITEM.pack(int(nid), *q)
        raw = np.asarray(f, dtype=np.float64) / (STANDARD_GRAVITY * ACC_LSB_G)
        acc += ACC_ITEM.pack(int(nid), *(int(max(-32768, min(32767, round(v)))) for v in raw))
    return encode_frame(bytes(quat) + bytes(acc))


class HipnucDecoder:
    """Incremental decoder: feed(bytes, t_arrival) -> list[Sample] (sensor = node id)."""

    def __init__(self):
        self.stats = DecoderStats()
        self._buf = bytearray()

    def reset(self):
        self._buf.clear()

    def feed(self, data, t_arrival):
        buf = self._buf
        buf += data
        out = []
        st = self.stats
        i, n = 0, len(buf)
        while True:
            j = buf.find(SYNC, i)
            if j < 0:
                keep = 1 if n > i and buf[n - 1] == SYNC[0] else 0   # a sync split across reads
                st.garbage_bytes += n - i - keep
                i = n - keep
                break
            st.garbage_bytes += j - i
            i = j
            if n - i < HEADER_LEN:
                break
            length, crc = struct.unpack_from("<HH", buf, i + 2)
            if length > MAX_PAYLOAD:           # implausible: not a frame start, retry one byte on
                st.malformed += 1
                st.garbage_bytes += 1
                i += 1
                continue
            end = i + HEADER_LEN + length
            if end > n:
                break                           # wait for the rest
            payload = bytes(buf[i + HEADER_LEN:end])
            if frame_crc(buf[i:i + 4], payload) != crc:
                st.bad_checksum += 1
                st.garbage_bytes += 1
                i += 1
                continue
            i = end
            st.frames += 1
            for s in self._payload(payload, t_arrival):
                st.samples += 1
                out.append(s)
        del buf[:i]
        return out

    def _payload(self, p, t):
        st = self.stats
        quats, accs = {}, {}
        k = 0
        while k < len(p):
            tag = p[k]
            if tag not in (TAG_QUAT, TAG_ACC):
                st.unknown += 1
                break
            if k + 2 > len(p):
                st.malformed += 1
                break
            count = p[k + 1]
            item = QUAT_ITEM if tag == TAG_QUAT else ACC_ITEM
            end = k + 2 + count * item.size
            if count > MAX_NODES or end > len(p):
                st.malformed += 1
                break
            for values in item.iter_unpack(p[k + 2:end]):
                (quats if tag == TAG_QUAT else accs)[values[0]] = values[1:]
            k = end
        out = []
        for nid, q in quats.items():
            a = accs.get(nid)
            if a is None:
                st.incomplete += 1
                continue
            if not all(math.isfinite(c) for c in q):
                st.malformed += 1
                continue
            norm = math.sqrt(sum(c * c for c in q))
            if not 0.9 <= norm <= 1.1:
                st.malformed += 1
                continue
            quat = np.array(q, dtype=np.float64) / norm
            f_sensor = np.array(a, dtype=np.float64) * (ACC_LSB_G * STANDARD_GRAVITY)
            out.append(Sample(nid, t, quat, free_acceleration(quat, f_sensor)))
        st.incomplete += sum(1 for nid in accs if nid not in quats)
        return out
