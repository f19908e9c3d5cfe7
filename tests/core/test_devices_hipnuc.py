"""HiPNUC HI221 hub decoder: round trips, resynchronisation, CRC counts, any chunking, and a real pty.
Bytes built from the vendor's field tables (not from our encoder): test_devices_hipnuc_vendor.py."""
import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from gaip_mocap.gaip_blender import calibration as cal
from gaip_mocap.gaip_blender.devices import hipnuc
from gaip_mocap.gaip_blender.devices import hipnuc_records as rec
from gaip_mocap.gaip_blender.devices.rig import FRESH, PortSpec, Rig
from gaip_mocap.gaip_blender.devices.sample import free_acceleration
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.rotations import axis_angle_to_quat, axis_rotation, geodesic_angle, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from test_calibration import smooth_motion
from conftest import default_sigint  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ACC_STEP = hipnuc.ACC_LSB_G * 9.80665          # m/s^2 per LSB of the legacy 0x75 record
# int16 in 0.001 g (legacy): half a step per sensor axis at most, rotated into the world;
# float32 in g (0x91): rounding only
ACC_TOL = {"legacy": np.sqrt(3) * 0.5 * ACC_STEP + 1e-5, "0x62": 1e-4}


def _frames(rng, n_frames, n_nodes=6):
    """[(frame bytes, quats (n,4), f_sensor (n,3))] with node ids 0..n_nodes-1."""
    out = []
    for _ in range(n_frames):
        q = axis_angle_to_quat(rng.normal(size=(n_nodes, 3)))
        f = rng.normal(scale=5.0, size=(n_nodes, 3)) + [0, 0, 9.8]
        out.append((hipnuc.encode_nodes(zip(range(n_nodes), q, f)), q, f))
    return out


def _angle_deg(q1, q2):
    return np.degrees(geodesic_angle(quat_to_matrix(q1), quat_to_matrix(q2)))


def _assert_frame(samples, q, f, layout="0x62"):
    assert [s.sensor for s in samples] == list(range(len(q)))
    for s, qi, fi in zip(samples, q, f):
        assert _angle_deg(s.quat, qi) < 1e-3                     # float32 on the wire
        assert np.linalg.norm(s.acc - free_acceleration(qi, fi)) <= ACC_TOL[layout]
        assert np.isnan(s.t_device) == (layout == "legacy")     # legacy records carry no clock


def test_crc_is_xmodem_over_header_and_payload():
    assert hipnuc.crc16(b"123456789") == 0x31C3           # the CRC catalogue's check value
    payload = bytes(range(20))
    frame = hipnuc.encode_frame(payload)
    length, crc = struct.unpack_from("<HH", frame, 2)
    assert frame[:2] == b"\x5a\xa5" and length == len(payload) and frame[6:] == payload
    assert crc == hipnuc.crc16(frame[:4] + payload)


@pytest.mark.parametrize("layout", hipnuc.LAYOUTS)
def test_round_trip_through_the_simulators_bytes(layout):
    ori, acc = smooth_motion(T=60)
    sim = Simulator(ori, acc, protocol="hipnuc", seed=2, calibration_phase=False, keep_log=True,
                    hipnuc_layout=layout)
    data = b"".join(sim.frame_bytes(k / 60.0)[0] for k in range(60))
    dec = hipnuc.HipnucDecoder()
    out = dec.feed(data, 1.0)
    assert dec.stats.frames == 60 and dec.stats.bad_checksum == 0 and dec.stats.garbage_bytes == 0
    assert dec.stats.unknown == dec.stats.malformed == dec.stats.incomplete == 0
    assert len(out) == len(sim.log) == 360
    for k in range(60):
        log = sim.log[6 * k:6 * k + 6]
        _assert_frame(out[6 * k:6 * k + 6], np.stack([e[2] for e in log]), np.stack([e[3] for e in log]), layout)
    if layout == "0x62":                    # the nodes' clock in ms, one frame period apart
        steps = np.diff([s.t_device for s in out[::6]])
        assert np.all(np.abs(steps - 1 / 60) <= 0.0011)


def test_simulator_fills_every_0x91_field_and_a_dropped_legacy_node_leaves_its_slot_zero():
    ori, acc = smooth_motion(T=10)
    sim = Simulator(ori, acc, protocol="hipnuc", seed=1, calibration_phase=False, noise_deg=0.0)
    sim.frame_bytes(0.0)
    frame = sim.frame_bytes(1 / 60)[0]
    tag, gwid, n = frame[6:9]
    assert (tag, n) == (rec.TAG_GW, 6) and len(frame) == 6 + 8 + 6 * 76
    r = rec.HI91.unpack_from(frame, 6 + 8 + 2 * 76)
    quat, r_is = sim.measure(1 / 60)[0][2], sim.measure(1 / 60)[2][2]
    assert r[0] == rec.TAG_HI91 and r[1] == 2
    assert _angle_deg(np.array(r[18:22]), quat) < 1e-3
    assert np.linalg.norm(r[9:12]) > 0                                   # gyro from the motion
    roll, pitch, yaw = np.radians(r[15:18])    # Euler as the vendor's example frame has them
    r_eul = axis_rotation("Z", yaw) @ axis_rotation("X", pitch) @ axis_rotation("Y", roll)
    assert np.degrees(geodesic_angle(r_eul, r_is)) < 1e-3
    legacy = hipnuc.encode_nodes([(0, [1, 0, 0, 0], [0, 0, 9.8]), (2, [1, 0, 0, 0], [0, 0, 9.8])],
                                 "legacy", slots=6)
    assert legacy[6:10] == bytes([rec.TAG_EXT, 0, 0, 6]) and legacy[10 + 1 + 16:10 + 1 + 32] == bytes(16)
    dec = hipnuc.HipnucDecoder()
    assert [s.sensor for s in dec.feed(legacy, 0.0)] == [0, 2] and dec.stats.incomplete == 0


def test_eight_nodes_and_any_node_ids():
    rng = np.random.default_rng(3)
    q = axis_angle_to_quat(rng.normal(size=(8, 3)))
    f = rng.normal(size=(8, 3))
    ids = [7, 3, 200, 0, 1, 2, 5, 4]
    out = hipnuc.HipnucDecoder().feed(hipnuc.encode_nodes(zip(ids, q, f)), 0.0)
    assert [s.sensor for s in out] == ids
    with pytest.raises(ValueError, match="at most 8"):
        hipnuc.encode_nodes([(i, [1, 0, 0, 0], [0, 0, 9.8]) for i in range(9)])
    # legacy frames are slot-indexed: the slot is the id, in order
    slots = [7, 3, 6, 0, 1, 2, 5, 4]
    out = hipnuc.HipnucDecoder().feed(hipnuc.encode_nodes(zip(slots, q, f), "legacy"), 0.0)
    assert [s.sensor for s in out] == list(range(8))
    assert all(_angle_deg(s.quat, q[slots.index(s.sensor)]) < 1e-3 for s in out)
    with pytest.raises(ValueError, match="slot-indexed"):
        hipnuc.encode_nodes(zip(ids, q, f), "legacy", slots=8)


def test_garbage_between_and_inside_frames_resynchronises_and_counts_bad_crcs():
    rng = np.random.default_rng(11)
    frames = _frames(rng, 300)
    parts, inside, false_long = [], set(), 0
    for k, (b, _, _) in enumerate(frames):
        r = rng.random()
        if r < 0.15:          # junk rich in sync bytes, sometimes a false header with a plausible length
            g = b""
            for _ in range(int(rng.integers(1, 6))):
                g += b"\x5a\xa5"[:int(rng.integers(0, 3))] + rng.bytes(int(rng.integers(0, 10)))
            if rng.random() < 0.5:
                g += b"\x5a\xa5" + struct.pack("<H", int(rng.integers(1, hipnuc.MAX_PAYLOAD)))
            parts.append(g)
        elif r < 0.2:         # an implausible length right before a good frame
            parts.append(b"\x5a\xa5\xff\x7f")
            false_long += 1
        if 0.2 <= r < 0.3:    # bytes inserted into, or a byte changed in, the frame itself
            b = bytearray(b)
            pos = int(rng.integers(6, len(b)))
            if rng.random() < 0.5:
                b[pos:pos] = rng.integers(0, 256, size=int(rng.integers(1, 8)), dtype=np.uint8).tobytes()
            else:
                b[pos] ^= int(rng.integers(1, 256))
            b = bytes(b)
            inside.add(k)
        parts.append(b)
    dec = hipnuc.HipnucDecoder()
    out = dec.feed(b"".join(parts), 0.0)
    assert inside and false_long
    assert dec.stats.bad_checksum >= len(inside)
    assert dec.stats.malformed >= false_long and dec.stats.garbage_bytes > 0
    # every untouched frame comes through, each as its six samples in node order
    assert len(out) % 6 == 0
    good = [k for k in range(len(frames)) if k not in inside]
    assert len(out) == 6 * len(good)
    for j, k in enumerate(good):
        _assert_frame(out[6 * j:6 * j + 6], frames[k][1], frames[k][2])


def _stream(seed):
    rng = np.random.default_rng(seed)
    parts = []
    for b, _, _ in _frames(rng, 40):
        if rng.random() < 0.3:
            parts.append(b"\x5a" + rng.integers(0, 256, size=int(rng.integers(0, 20)), dtype=np.uint8).tobytes())
        if rng.random() < 0.1:
            b = b[:10] + bytes([b[10] ^ 0x40]) + b[11:]
        parts.append(b)
    return b"".join(parts) + b"\x5a"


@pytest.mark.parametrize("seed", range(3))
def test_split_anywhere_gives_the_same_samples_and_counts(seed):
    data = _stream(seed)
    whole = hipnuc.HipnucDecoder()
    ref = whole.feed(data, 0.0)
    assert len(ref) > 100 and whole.stats.bad_checksum > 0
    rng = np.random.default_rng(50 + seed)
    cuts = np.cumsum(rng.integers(1, 40, size=len(data)))
    cuts = [0, *cuts[cuts < len(data)], len(data)]
    for chunks in ([data[i:i + 1] for i in range(len(data))], [data[a:b] for a, b in zip(cuts, cuts[1:])]):
        dec = hipnuc.HipnucDecoder()
        got = [s for c in chunks for s in dec.feed(c, 0.0)]
        assert [s.sensor for s in got] == [s.sensor for s in ref]
        assert all(np.array_equal(a.quat, b.quat) and np.array_equal(a.acc, b.acc) for a, b in zip(got, ref))
        assert dec.stats.as_dict() == whole.stats.as_dict()


def test_unknown_tags_short_records_and_bad_values_are_counted_not_fatal():
    q, f = [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 9.80665]
    body = hipnuc.encode_nodes([(0, q, f), (1, q, f)])[6:]
    nan_node = rec.pack_hi91(3, [float("nan"), 0, 0, 0], [0, 0, 1])
    legacy_quat_only = bytes([rec.TAG_EXT, 0, 0, 3]) + bytes([rec.TAG_RF_QUAT]) + bytes(32) + rec.RF_QUAT.pack(*q)
    # an overrun record counts malformed, then (as in the vendor's Python reader) parsing goes on one
    # byte further, where the rest of it is skipped as one run of unknown bytes
    overrun = {"malformed": 1, "unknown": 1}
    cases = {       # name: (payload, samples (node ids 0, 1), the counters that say what happened)
        "unknown tag after known records": (body + b"\x99\x05\x01\x02", 2, {"unknown": 1}),
        "unknown tag first, skipped as the vendor does": (b"\x99" + body, 2, {"unknown": 1}),
        "0x91 record overruns the payload": (body + bytes([rec.TAG_HI91, 4, 0]), 2, overrun),
        "0x62 node count overruns the payload": (body + bytes([rec.TAG_GW, 0, 3, 0, 0, 0, 0, 0]), 2, overrun),
        "legacy slot with no acceleration": (body + legacy_quat_only, 2, {"incomplete": 1}),
        "NaN quaternion": (body + nan_node, 2, {"malformed": 1}),
        "null node record": (body + rec.pack_gw([rec.pack_hi91(4, q, [0, 0, 1], tag=rec.TAG_NULL)]), 2, {}),
        "empty payload": (b"", 0, {}),
    }
    for name, (payload, n, counters) in cases.items():
        dec = hipnuc.HipnucDecoder()
        out = dec.feed(hipnuc.encode_frame(payload), 0.0)
        assert [s.sensor for s in out] == [0, 1][:n], name
        assert all(np.allclose(s.acc, 0.0, atol=1e-5) for s in out), name   # gravity removed along up
        counts = {k: v for k, v in dec.stats.as_dict().items() if k in ("unknown", "malformed", "incomplete") and v}
        assert counts == counters, (name, counts)
        assert dec.stats.frames == 1, name


def test_cli_streams_hipnuc_on_one_hub_port(tmp_path):
    clip = tmp_path / "clip.npz"
    ori, acc = smooth_motion(T=120)
    np.savez(clip, ori=ori, acc=acc)
    cmd = [sys.executable, "-m", "gaip_blender", "simulate", str(clip), "--protocol", "hipnuc", "--json",
           "--seed", "4", "--no-calibration-phase", "--loop"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    try:
        info = json.loads(proc.stdout.readline())
        assert info["protocol"] == "hipnuc" and [p["label"] for p in info["ports"]] == ["hub"]
        dec = hipnuc.HipnucDecoder()
        samples = []
        with serial.Serial(info["ports"][0]["path"], timeout=0.05) as ser:
            end = time.monotonic() + 10.0
            while time.monotonic() < end and len(samples) < 60:
                samples += dec.feed(ser.read(ser.in_waiting or 1), time.monotonic())
        # a pty that overflowed before the first read can truncate a frame or two, nothing more
        assert dec.stats.bad_checksum <= 2 and {s.sensor for s in samples} == set(range(6))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:   # never hang the suite; say what the child printed
            proc.kill()
            _, err = proc.communicate()
            raise AssertionError(f"simulate did not stop within 30 s of SIGINT; stderr: {err[-2000:]}") from None
    assert proc.returncode == 130, err


def test_real_pty_rig_calibrates_back_to_the_hidden_truth(tmp_path):
    ori, acc = smooth_motion(T=61)
    sim = Simulator(ori, acc, protocol="hipnuc", seed=5, hold_s=1.0, tpose_s=1.0, link_dir=str(tmp_path)).open()
    rig = Rig([PortSpec(sim.paths[0], "hipnuc")], IMU_NAMES).start()
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not rig.readers[0].connected:
            time.sleep(0.01)
        assert rig.readers[0].connected, rig.readers[0].last_error
        sim.start()
        assert sim.wait(20.0)
        end = time.monotonic() + 10.0          # the last bytes may still be on their way
        while time.monotonic() < end and rig.assembler.samples.sum() < sim.samples_sent.sum():
            time.sleep(0.01)
        frames = list(rig.frames)
        status = rig.status()
    finally:
        rig.stop()
        sim.close()
    assert np.array_equal(rig.assembler.samples, sim.samples_sent)
    assert all(s["connected"] and s["bad_checksums"] == 0 for s in status)
    assert sum(np.all(f.state == FRESH) for f in frames) > len(frames) / 2

    def window(a, b):
        sel = [f for f in frames if a <= f.t - sim.started_at < b and np.all(f.state == FRESH)]
        assert len(sel) > 10, (a, b, len(sel))
        return np.stack([f.quat for f in sel]), np.stack([f.acc for f in sel]), None

    c = cal.calibrate(window(0.2, 0.8), window(1.2, 1.8))
    assert np.degrees(geodesic_angle(c.R_GI, sim.R_GI)).max() < 2.0
    assert np.degrees(geodesic_angle(c.R_BS, sim.R_BS)).max() < 2.0


def test_simulated_drops_and_garbage_lose_whole_frames_only():
    ori, acc = smooth_motion(T=60)
    sim = Simulator(ori, acc, protocol="hipnuc", seed=9, calibration_phase=False, drop=0.1, garbage=0.3,
                    keep_log=True)
    data = b"".join(sim.frame_bytes(k / 60.0)[0] for k in range(60))
    dec = hipnuc.HipnucDecoder()
    out = dec.feed(data, 0.0)
    assert sim.garbage_events > 0 and sim.samples_dropped.sum() > 0
    assert dec.stats.garbage_bytes > 0 and dec.stats.incomplete == 0
    assert 0 < len(out) < int(sim.samples_sent.sum())
    for s in out:     # every decoded sample is one that was sent (matched on the float32 quaternion)
        match = [e for e in sim.log if e[1] == s.sensor and _angle_deg(e[2], s.quat) < 1e-3]
        assert match, s
