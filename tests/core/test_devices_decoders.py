"""Protocol decoders: exact round trips, resynchronisation after garbage, bad-checksum counts."""
import struct

import numpy as np
import pytest

from gaip_mocap.gaip_blender.devices import gaip_line, witmotion
from gaip_mocap.gaip_blender.devices.sample import specific_force
from gaip_mocap.gaip_blender.rotations import axis_angle_to_quat, geodesic_angle, quat_to_matrix


def _random_samples(rng, n):
    quats = axis_angle_to_quat(rng.normal(size=(n, 3)))
    acc = rng.normal(scale=3.0, size=(n, 3))
    return quats, acc


def _chunks(rng, data):
    """Split bytes at random places, like reads of a serial port do."""
    cuts = np.sort(rng.choice(np.arange(1, len(data)), size=min(len(data) - 1, len(data) // 7), replace=False))
    return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)])]


def _decode(decoder, rng, data):
    out = []
    for c in _chunks(rng, data):
        out += decoder.feed(c, 0.0)
    return out


def _assert_matches(samples, quats, acc, rot_tol_deg, acc_tol):
    for s in samples:
        errs = np.degrees(geodesic_angle(quat_to_matrix(s.quat)[None], quat_to_matrix(quats)))
        k = int(np.argmin(errs))
        assert errs[k] < rot_tol_deg
        assert np.linalg.norm(s.acc - acc[k]) < acc_tol


ENCODERS = {
    "witmotion": lambda q, a, i: witmotion.encode_sample(q, specific_force(q, a)),
    "gaip": lambda q, a, i: gaip_line.encode_sample(i % 6, i * 16667, q, specific_force(q, a)),
}
DECODERS = {"witmotion": witmotion.WitMotionDecoder, "gaip": gaip_line.GaipLineDecoder}


@pytest.mark.parametrize("proto", ["witmotion", "gaip"])
def test_round_trip_is_exact_to_quantisation(proto):
    rng = np.random.default_rng(1)
    quats, acc = _random_samples(rng, 200)
    data = b"".join(ENCODERS[proto](q, a, i) for i, (q, a) in enumerate(zip(quats, acc)))
    dec = DECODERS[proto]()
    out = _decode(dec, rng, data)
    assert len(out) == 200
    assert dec.stats.bad_checksum == 0 and dec.stats.garbage_bytes == 0
    for s, q, a in zip(out, quats, acc):
        assert np.degrees(geodesic_angle(quat_to_matrix(s.quat), quat_to_matrix(q))) < 0.05
        assert np.linalg.norm(s.acc - a) < 0.05   # m/s^2; int16 over 16 g / 1 mm/s^2 steps


@pytest.mark.parametrize("proto", ["witmotion", "gaip"])
@pytest.mark.parametrize("seed", range(6))
def test_resync_after_random_garbage_with_bounded_loss(proto, seed):
    rng = np.random.default_rng(100 + seed)
    n = 300
    quats, acc = _random_samples(rng, n)
    parts, bursts = [], 0
    for i, (q, a) in enumerate(zip(quats, acc)):
        if rng.random() < 0.2:
            # garbage rich in the protocols' own start bytes, so false starts really happen
            g = rng.integers(0, 256, size=int(rng.integers(1, 40)), dtype=np.uint8)
            g[rng.random(g.size) < 0.3] = ord("$") if proto == "gaip" else 0x55
            parts.append(g.tobytes())
            bursts += 1
        parts.append(ENCODERS[proto](q, a, i))
    dec = DECODERS[proto]()
    out = _decode(dec, rng, b"".join(parts))
    # a burst can at worst swallow the frame after it (a false start overlapping it)
    assert len(out) >= n - bursts
    assert len(out) >= 0.95 * n
    assert dec.stats.garbage_bytes > 0
    _assert_matches(out, quats, acc, rot_tol_deg=0.1, acc_tol=0.1 if proto == "gaip" else 0.05)


@pytest.mark.parametrize("proto", ["witmotion", "gaip"])
def test_corrupted_frames_count_as_bad_checksums_and_are_dropped(proto):
    rng = np.random.default_rng(7)
    quats, acc = _random_samples(rng, 200)
    parts, corrupted = [], set()
    for i, (q, a) in enumerate(zip(quats, acc)):
        b = bytearray(ENCODERS[proto](q, a, i))
        if rng.random() < 0.15:
            if proto == "witmotion":
                pos = len(b) - 11 + int(rng.integers(2, 10))   # a value byte of the 0x59 frame
                b[pos] = (b[pos] + int(rng.integers(1, 256))) & 0xFF
            else:
                digits = [k for k, c in enumerate(b) if chr(c).isdigit() and k < b.index(b"*")]
                pos = int(rng.choice(digits))
                b[pos] = ord("0") + (b[pos] - ord("0") + int(rng.integers(1, 10))) % 10
            corrupted.add(i)
        parts.append(bytes(b))
    dec = DECODERS[proto]()
    out = _decode(dec, rng, b"".join(parts))
    assert dec.stats.bad_checksum >= len(corrupted) > 0
    assert len(out) == 200 - len(corrupted)
    good = [i for i in range(200) if i not in corrupted]
    _assert_matches(out, quats[good], acc[good], rot_tol_deg=0.1, acc_tol=0.1)


def test_witmotion_detects_scalar_last_quaternions_from_angles():
    rng = np.random.default_rng(3)
    quats, acc = _random_samples(rng, 20)
    data = b"".join(witmotion.encode_sample(q, specific_force(q, a), quat_order="xyzw")
                    for q, a in zip(quats, acc))
    dec = witmotion.WitMotionDecoder()
    out = dec.feed(data, 0.0)
    assert dec.quat_order == "xyzw" and dec.quat_order_source == "detected"
    late = out[witmotion.WitMotionDecoder.VOTES_TO_LOCK:]
    _assert_matches(late, quats, acc, rot_tol_deg=0.1, acc_tol=0.05)
    # and the default (scalar first, WitMotion's manual) is also confirmed by data
    data = b"".join(witmotion.encode_sample(q, specific_force(q, a)) for q, a in zip(quats, acc))
    dec = witmotion.WitMotionDecoder()
    dec.feed(data, 0.0)
    assert dec.quat_order == "wxyz" and dec.quat_order_source == "detected"


def test_witmotion_falls_back_to_angles_without_quaternion_frames():
    rng = np.random.default_rng(4)
    quats, acc = _random_samples(rng, 30)
    data = b""
    for q, a in zip(quats, acc):
        full = witmotion.encode_sample(q, specific_force(q, a))
        data += full[:-11]   # drop the 0x59 frame
    out = witmotion.WitMotionDecoder().feed(data, 0.0)
    assert len(out) == 30 - witmotion.WitMotionDecoder.ANGLE_ONLY_AFTER + 1
    quats, acc = quats[-len(out):], acc[-len(out):]
    _assert_matches(out, quats, acc, rot_tol_deg=0.1, acc_tol=0.05)


def test_witmotion_config_commands():
    cmd = witmotion.config_command(witmotion.REG_RATE, witmotion.RATE_CODES[100])
    assert cmd == bytes([0xFF, 0xAA, 0x03, 0x09, 0x00])
    assert witmotion.parse_config_commands(b"junk" + witmotion.rate_commands(200)) == [
        (0x69, 0xB588), (0x03, 0x0B), (0x00, 0)]
    with pytest.raises(ValueError, match="60 Hz"):
        witmotion.rate_commands(60)


def test_gaip_line_checksum_hello_status_and_timestamp_wrap():
    line = gaip_line.encode_line(["GAIP", "0", "0", "10000", "0", "0", "0", "0", "0", "9807"])
    body = line[1:line.index(b"*")]
    assert int(line[line.index(b"*") + 1:-2], 16) == np.bitwise_xor.reduce(np.frombuffer(body, np.uint8))
    dec = gaip_line.GaipLineDecoder()
    data = (gaip_line.encode_hello(6, "esp32") + gaip_line.encode_status(3, 1)
            + gaip_line.encode_sample(2, 0xFFFFFF00, [1, 0, 0, 0], [0, 0, 9.80665])
            + gaip_line.encode_sample(2, 0x100, [1, 0, 0, 0], [0, 0, 9.80665]))
    out = dec.feed(data, 1.0)
    assert dec.hello == (1, 6, "esp32") and dec.sensor_status == {3: 1}
    assert [s.sensor for s in out] == [2, 2]
    assert out[1].t_device - out[0].t_device == pytest.approx(0x200 * 1e-6)
    assert np.allclose(out[0].acc, 0.0, atol=1e-3)   # gravity along the world up axis is removed
    assert dec.stats.malformed == 0 and dec.stats.unknown == 0


def _register_reply(regs):
    """WitMotion's answer to a register read: 0x55 0x5F, four registers u16 LE, sum checksum."""
    body = bytes([0x55, 0x5F]) + struct.pack("<4H", *regs)
    return body + bytes([sum(body) & 0xFF])


def test_witmotion_register_read_reply_is_a_valid_frame_anywhere_in_the_stream():
    rng = np.random.default_rng(8)
    quats, acc = _random_samples(rng, 10)
    cycles = [witmotion.encode_sample(q, specific_force(q, a)) for q, a in zip(quats, acc)]
    reply = _register_reply([0x0006, 0x0000, 0xFFFF, 0x1255])
    data = b"".join(cycles[:5]) + reply + cycles[5][:11] + reply + cycles[5][11:] + b"".join(cycles[6:])
    dec = witmotion.WitMotionDecoder()
    out = _decode(dec, rng, data)
    assert len(out) == 10 and dec.stats.incomplete == 0
    assert dec.stats.garbage_bytes == dec.stats.bad_checksum == dec.stats.unknown == 0
    assert dec.stats.frames == 4 * 10 + 2
    assert dec.register_reply == (0x0006, 0x0000, 0xFFFF, 0x1255)
    for s, q, a in zip(out, quats, acc):
        assert np.degrees(geodesic_angle(quat_to_matrix(s.quat), quat_to_matrix(q))) < 0.05
        assert np.linalg.norm(s.acc - a) < 0.05


@pytest.mark.parametrize("angles", [True, False])
def test_witmotion_never_pairs_a_quaternion_with_the_previous_cycles_acceleration(angles):
    rng = np.random.default_rng(9)
    n, lost = 40, {10, 25}          # cycle k loses its 0x59 and cycle k + 1 its 0x51
    quats, acc = _random_samples(rng, n)
    data = b""
    for k, (q, a) in enumerate(zip(quats, acc)):
        c = witmotion.encode_sample(q, specific_force(q, a), angles=angles)
        data += c[11 if k - 1 in lost else 0:-11 if k in lost else None]
    dec = witmotion.WitMotionDecoder()
    out = _decode(dec, rng, data)
    good = [k for k in range(n) if k not in lost and k - 1 not in lost]
    assert len(out) == len(good) and dec.stats.incomplete == len(lost)
    for s, k in zip(out, good):
        assert np.degrees(geodesic_angle(quat_to_matrix(s.quat), quat_to_matrix(quats[k]))) < 0.05
        assert np.linalg.norm(s.acc - acc[k]) < 0.05
