"""HiPNUC IMUs: the HI221 hub (up to 8 wireless nodes on one port) and single HI226/HI229 modules.
Layouts and their vendor sources: docs/hipnuc-protocol.md; record structs: hipnuc_records.

Frame (little-endian): 0x5A 0xA5 | len u16 | crc u16 | payload (len bytes), crc = CRC-16/XMODEM
over the 4 header bytes then the payload (products `drivers/hipnuc_dec.c` `decode_hipnuc`,
`hipnuc_crc16`). The payload is a sequence of tagged records; samples come from:
- 0x91 (one node: id, acc in g, quaternion w x y z, system time ms): a single module, or
- 0x62 (current HI221 gateways): header (gateway id, N) + N 0x91 records, or
- legacy HI221 gateways: 0x61 (slot count N, default 8) + 0x71 (N float quaternions) + 0x75
  (N int16 accelerations in 0.001 g), slot-indexed: slot i is the node with user id i.
A tag the vendor does not define is skipped one byte at a time, as the vendor's decoders do
(counted `unknown` once per run of skipped bytes); other known records are stepped over whole.
A record that overruns the payload counts `malformed` and parsing goes on one byte further.

One sample per node with a usable quaternion and acceleration; `sensor` = node id (legacy: slot),
`t_device` = the 0x91 system time (unwrapped, seconds), NaN for legacy frames.

World frame: HiPNUC reports North-West-Up, a right-handed z-up frame, which is what `sample`
expects from every device (calibration measures the heading anyway): quaternions pass through and
gravity is removed along z.
"""
import math
import struct

import numpy as np

from . import hipnuc_records as rec
from .sample import STANDARD_GRAVITY, DecoderStats, Sample, free_acceleration

SYNC = b"\x5a\xa5"
HEADER_LEN = 6
MAX_PAYLOAD = 1023          # the vendor's Python reader's limit; 8 nodes in 0x62 take 616 bytes
MAX_NODES = 8               # per HI221 gateway, HiPNUC's HI221 user guide
ACC_LSB_G = rec.RF_ACC_LSB_G
LAYOUTS = ("0x62", "legacy")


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


def encode_nodes(nodes, layout="0x62", system_time_ms=0, gateway_id=0, slots=None):
    """One gateway frame. nodes: [(node id, quat wxyz sensor -> NWU, f_sensor m/s^2 gravity included
    [, gyro deg/s])]. layout "0x62": a 0x91 record per node; "legacy": 0x61 + 0x71 + 0x75 with
    `slots` slots (default: highest id + 1), node id = slot, slots without a node left zero."""
    nodes = list(nodes)
    if len(nodes) > MAX_NODES:
        raise ValueError(f"a HI221 hub carries at most {MAX_NODES} nodes, got {len(nodes)}")
    if layout not in LAYOUTS:
        raise ValueError(f"HiPNUC layout must be one of {LAYOUTS}, not {layout!r}")
    items = []
    for nid, q, f, *gyro in nodes:
        q = np.asarray(q, dtype=np.float64)
        items.append((int(nid), q / np.linalg.norm(q), np.asarray(f, dtype=np.float64) / STANDARD_GRAVITY,
                      gyro[0] if gyro else (0.0, 0.0, 0.0)))
    if layout == "0x62":
        return encode_frame(rec.pack_gw((rec.pack_hi91(nid, q, a, g, system_time_ms=system_time_ms)
                                         for nid, q, a, g in items), gateway_id))
    n_slots = slots if slots is not None else max((nid for nid, *_ in items), default=-1) + 1
    table = [None] * n_slots
    for nid, q, a, _ in items:
        if not 0 <= nid < n_slots:
            raise ValueError(f"legacy HI221 frames are slot-indexed: node id {nid} is outside 0..{n_slots - 1}")
        table[nid] = (q, a)
    return encode_frame(rec.pack_legacy(table, gateway_id))


class HipnucDecoder:
    """Incremental decoder: feed(bytes, t_arrival) -> list[Sample] (sensor = node id)."""

    def __init__(self):
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._clock = {}        # node id -> (last system_time ms, wraps)

    def reset(self):
        self._buf.clear()
        self._clock.clear()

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
        out = []
        slots, rf_quat, rf_acc = rec.LEGACY_DEFAULT_SLOTS, None, None
        k, skipping = 0, False
        while k < len(p):
            tag = p[k]
            size = rec.record_size(p, k, slots)
            if size is None:
                if not skipping:
                    st.unknown += 1
                skipping = True
                k += 1
                continue
            skipping = False
            if k + size > len(p):
                st.malformed += 1
                k += 1
                continue
            if tag == rec.TAG_HI91:
                self._node(out, rec.HI91.unpack_from(p, k), t)
            elif tag == rec.TAG_GW:
                for r in rec.gw_records(p, k):
                    if r[0] == rec.TAG_HI91:
                        self._node(out, r, t)
                    elif r[0] != rec.TAG_NULL:
                        st.malformed += 1
            elif tag == rec.TAG_EXT:
                slots = rec.ext_slots(p, k)
            elif tag == rec.TAG_RF_QUAT:
                rf_quat = rec.rf_slots(p, k, rec.RF_QUAT, slots)
            elif tag == rec.TAG_RF_ACC:
                rf_acc = rec.rf_slots(p, k, rec.RF_ACC, slots)
            k += size
        if rf_quat is not None or rf_acc is not None:
            self._legacy(out, rf_quat, rf_acc, t)
        return out

    def _node(self, out, r, t):
        nid, t_ms, acc_g, quat = r[1], r[5], r[6:9], r[18:22]
        s = self._sample(nid, t, quat, [a * STANDARD_GRAVITY for a in acc_g])
        if s is not None:
            out.append(s._replace(t_device=self._unwrap(nid, t_ms)))

    def _legacy(self, out, rf_quat, rf_acc, t):
        for nid in range(max(len(rf_quat or ()), len(rf_acc or ()))):
            q = rf_quat[nid] if rf_quat is not None and nid < len(rf_quat) else None
            a = rf_acc[nid] if rf_acc is not None and nid < len(rf_acc) else None
            q_empty, a_empty = q is None or not any(q), a is None or not any(a)
            if q_empty or a_empty:
                # a slot with no node is all zeros: only a half-filled slot is worth counting
                self.stats.incomplete += q_empty != a_empty
                continue
            s = self._sample(nid, t, q, [v * (ACC_LSB_G * STANDARD_GRAVITY) for v in a])
            if s is not None:
                out.append(s)

    def _sample(self, nid, t, q, f_sensor):
        if not all(math.isfinite(c) for c in (*q, *f_sensor)):
            self.stats.malformed += 1
            return None
        norm = math.sqrt(sum(c * c for c in q))
        if not 0.9 <= norm <= 1.1:
            self.stats.malformed += 1
            return None
        quat = np.array(q, dtype=np.float64) / norm
        return Sample(nid, t, quat, free_acceleration(quat, f_sensor))

    def _unwrap(self, nid, t_ms):
        last, wraps = self._clock.get(nid, (t_ms, 0))
        if t_ms < last and last - t_ms > 0x80000000:
            wraps += 1
        self._clock[nid] = (t_ms, wraps)
        return (t_ms + wraps * 0x100000000) * 1e-3
