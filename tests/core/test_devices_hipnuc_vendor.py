"""HiPNUC bytes built field by field from the vendor's own tables, independent of our encoder.

Offsets as HiPNUC publishes them (GitHub):
- hipnuc/products drivers/hipnuc_dec.h `hi91_t`, examples/python/parsers/hipnuc_serial_parser.py
  `_parse_hi91`: 0x91 is 76 bytes: +0 tag, +1 id, +3 temperature i8, +4 air pressure f32,
  +8 system_time u32 ms, +12 acc x y z f32 (g), +24 gyr f32 (deg/s), +36 mag f32 (uT),
  +48 roll pitch yaw f32 (deg), +60 quaternion w x y z f32.
- hipnuc/Uranus Uranus/serial/IMU/IMUData.cs `IMUData.Decode`: 0x62 = tag, gateway id, N,
  5 reserved, then N 0x91 records; legacy 0x61 = tag, -, gateway id, N; 0x71 = tag + N x 16
  (w x y z f32); 0x75 = tag + N x 6 (x y z i16, 0.001 g); 0x72 = tag + N x 6; no 0x61: N = 8.
- frame: 5A A5, len u16, crc u16, payload; crc per products drivers/hipnuc_dec.c `hipnuc_crc16`
  over bytes 0-3 then the payload.
"""
import struct

import numpy as np

from gaip_mocap.gaip_blender.devices.hipnuc import HipnucDecoder
from gaip_mocap.gaip_blender.rotations import quat_to_matrix

G = 9.80665


def vendor_crc(data):
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def frame(payload, crc_flip=0):
    head = b"\x5a\xa5" + struct.pack("<H", len(payload))
    return head + struct.pack("<H", vendor_crc(head + payload) ^ crc_flip) + payload


def hi91(node_id, quat, acc_g, t_ms=0, tag=0x91):
    b = bytearray(76)
    b[0], b[1] = tag, node_id
    struct.pack_into("<b", b, 3, -5)
    struct.pack_into("<f", b, 4, 101325.0)
    struct.pack_into("<I", b, 8, t_ms)
    struct.pack_into("<3f", b, 12, *acc_g)
    struct.pack_into("<3f", b, 24, 10.0, -20.0, 0.5)
    struct.pack_into("<3f", b, 36, 20.0, 0.0, -40.0)
    struct.pack_into("<3f", b, 48, 1.0, 2.0, 3.0)
    struct.pack_into("<4f", b, 60, *quat)
    return bytes(b)


def gw(records, gateway_id=3):
    return bytes([0x62, gateway_id, len(records), 0, 0, 0, 0, 0]) + b"".join(records)


def legacy(quats, accs_mg, count=True):
    out = bytes([0x61, 0, 7, len(quats)]) if count else b""
    out += b"\x71" + b"".join(struct.pack("<4f", *q) for q in quats)
    return out + b"\x75" + b"".join(struct.pack("<3h", *a) for a in accs_mg)


def f32(v):
    return np.array(struct.unpack(f"<{len(v)}f", struct.pack(f"<{len(v)}f", *v)), np.float64)


def expect(sample, node_id, quat, acc_g):
    q = f32(quat)
    q /= np.linalg.norm(q)
    assert sample.sensor == node_id
    assert np.allclose(sample.quat, q, atol=1e-12)
    free = quat_to_matrix(q) @ (f32(acc_g) * G) - [0.0, 0.0, G]      # world z up, gravity removed
    assert np.allclose(sample.acc, free, atol=1e-9)


def decode(*frames):
    dec = HipnucDecoder()
    return dec.feed(b"".join(frames), 5.0), dec.stats


Q = [[0.5, 0.5, 0.5, 0.5], [0.0, 1.0, 0.0, 0.0], [0.9238795, 0.0, 0.3826834, 0.0], [1.0, 0.0, 0.0, 0.0]]
A = [[0.1, -0.2, 1.0], [0.0, 0.0, -1.0], [0.7, 0.0, 0.7], [2.0, 1.0, -3.0]]


def test_a_single_0x91_record():
    out, st = decode(frame(hi91(5, Q[0], A[0], t_ms=123456)))
    assert len(out) == 1 and st.frames == 1 and st.malformed == st.unknown == 0
    expect(out[0], 5, Q[0], A[0])
    assert abs(out[0].t_device - 123.456) < 1e-12 and out[0].t_arrival == 5.0


def test_a_0x62_gateway_frame_with_several_nodes():
    ids = [3, 0, 7, 1]
    out, st = decode(frame(gw([hi91(i, q, a, t_ms=1000 + i) for i, q, a in zip(ids, Q, A)])))
    assert [s.sensor for s in out] == ids
    for s, i, q, a in zip(out, ids, Q, A):
        expect(s, i, q, a)
    assert np.allclose([s.t_device for s in out], [1.003, 1.0, 1.007, 1.001], rtol=0, atol=1e-12)
    # a null record (tag 0x00) is an empty place, not an error
    out, st = decode(frame(gw([hi91(0, Q[0], A[0]), hi91(9, Q[1], A[1], tag=0x00)])))
    assert [s.sensor for s in out] == [0] and st.malformed == 0


def test_legacy_0x61_0x71_0x75_slots():
    quats = [Q[0], Q[1], [0, 0, 0, 0], Q[2], Q[3]]          # slot 2: no node there
    accs = [[100, -200, 1000], [0, 0, -1000], [0, 0, 0], [700, 0, 700], [2000, 1000, -3000]]
    out, st = decode(frame(legacy(quats, accs)))
    assert [s.sensor for s in out] == [0, 1, 3, 4] and st.incomplete == st.malformed == 0
    for s in out:
        expect(s, s.sensor, quats[s.sensor], np.array(accs[s.sensor]) / 1000)
        assert np.isnan(s.t_device)
    # without 0x61 the slot count is 8; a 0x72 (Euler per slot) between is stepped over whole,
    # even though its bytes hold 0x75 and 0x91
    quats8, accs8 = [Q[k % 4] for k in range(8)], [[k * 10, 0, 1000] for k in range(8)]
    eul = b"\x72" + bytes([0x75, 0x91, 0x62, 0x71, 0, 0]) * 8
    body = legacy(quats8, accs8, count=False)
    k = body.index(b"\x75")
    out, st = decode(frame(body[:k] + eul + body[k:]))
    assert [s.sensor for s in out] == list(range(8)) and st.unknown == st.malformed == 0
    for s in out:
        expect(s, s.sensor, quats8[s.sensor], np.array(accs8[s.sensor]) / 1000)


def test_unknown_tag_is_skipped_and_the_next_record_decoded():
    out, st = decode(frame(b"\x99\x01\x02\x03" + hi91(2, Q[0], A[0])))
    assert [s.sensor for s in out] == [2] and st.unknown == 1 and st.malformed == 0
    expect(out[0], 2, Q[0], A[0])
    out, st = decode(frame(gw([hi91(2, Q[0], A[0])]) + b"\x98\x00\x10" + hi91(4, Q[1], A[1])))
    assert [s.sensor for s in out] == [2, 4] and st.unknown == 1 and st.malformed == 0
    expect(out[1], 4, Q[1], A[1])


def test_bad_crc_drops_the_frame_and_the_next_one_is_read():
    good = frame(hi91(1, Q[1], A[1]))
    out, st = decode(frame(hi91(0, Q[0], A[0]), crc_flip=0x0100), good)
    assert [s.sensor for s in out] == [1] and st.bad_checksum == 1 and st.frames == 1
    expect(out[0], 1, Q[1], A[1])
