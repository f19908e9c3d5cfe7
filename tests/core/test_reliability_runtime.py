"""Nothing lost, nothing silent (issue 17), the runtime half: damaged or lost records leave missing
frames at their own times (not a shift of everything after them), invalid samples are missing in every
importer, and a reader fails only with one InputError naming the file and the field."""
import json
import pickle
import struct
import zlib

import numpy as np
import pytest

from onnx_fixture import tiny_model  # noqa: F401 (a fixture)
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.importers import load_imu_file
from gaip_mocap.gaip_blender.rotations import axis_rotation, geodesic_angle, matrix_to_quat
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.take_solve import solve_take
from gaip_mocap.gaip_blender.takefile import MAGIC, TakeWriter, identity_calibration, read_take

FPS = 60.0
G = 9.80665


def spinning(n, fps=FPS):
    """Sensor s turns about y at 0.5 (s + 1) rad/s, so a frame's orientation says its time."""
    t = np.arange(n) / fps
    ori = axis_rotation("Y", t[:, None] * 0.5 * np.arange(1, 7))
    acc = np.stack([np.sin(t), np.cos(t), 0.1 * t], axis=-1)[:, None] * np.arange(1, 7)[None, :, None]
    return ori, acc


def write_take(path, ori, acc, fps=FPS):
    with TakeWriter(path, fps, IMU_NAMES, calibration=identity_calibration(6), fsync_interval=0) as w:
        w.append_many(np.arange(len(ori)) / fps, matrix_to_quat(ori), acc)
        w.add_metadata({"subject": "test"})
    return path


def record_span(path):
    take = read_take(path)
    return take.data_offset, take.header["record_size"]


def flip_bits(path, records, bits, seed=0):
    """Flip `bits` random bits spread over the given record indices (each of them at least once)."""
    start, size = record_span(path)
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    which = np.concatenate([records, rng.choice(records, bits - len(records))]) if bits > len(records) else records
    done = set()
    for r in which:
        while True:
            bit = (start + int(r) * size) * 8 + int(rng.integers(size * 8))
            if bit not in done:
                break
        done.add(bit)
        data[bit // 8] ^= 1 << (bit % 8)
    path.write_bytes(bytes(data))


def set_header(path, **values):
    """Rewrite header keys (with a good CRC): a header a writer could have produced."""
    data = path.read_bytes()
    hlen = struct.unpack_from("<I", data, len(MAGIC) + 4)[0]
    start = len(MAGIC) + 8
    header = json.loads(data[start:start + hlen])
    header.update(values)
    head = json.dumps(header).encode()
    path.write_bytes(MAGIC + struct.pack("<II", 1, len(head)) + head + struct.pack("<I", zlib.crc32(head))
                     + data[start + hlen + 4:])


# -- time is data ---------------------------------------------------------------------------------
@pytest.mark.parametrize("bits,records", [(1, [137]), (5, [0, 90, 91, 300, 301]),
                                          (50, list(range(100, 120)) + list(range(400, 427)))])
def test_damaged_records_leave_missing_frames_at_their_own_times(tmp_path, bits, records):
    n = 600
    ori, acc = spinning(n)
    clean = load_imu_file(write_take(tmp_path / "clean.gtake", ori, acc))
    path = write_take(tmp_path / "hit.gtake", ori, acc)
    flip_bits(path, records, bits)
    rec = load_imu_file(path)
    lost = np.isin(np.arange(n), records)
    assert len(rec) == n and (rec.missing_frames == lost).all()
    keep = ~lost
    assert np.array_equal(rec.ori[keep], clean.ori[keep]) and np.array_equal(rec.acc[keep], clean.acc[keep])
    assert np.abs(geodesic_angle(rec.ori[keep], ori[keep])).max() < 1e-6    # each frame at its own time
    assert rec.valid[keep].all() and not rec.valid[lost].any()
    held = np.maximum.accumulate(np.where(lost, 0, np.arange(n)))
    held[:np.argmax(keep)] = np.argmax(keep)                               # before the first: the first
    assert np.array_equal(rec.ori, clean.ori[held])                        # gaps hold the record before
    assert np.allclose(rec.timestamps, np.arange(n) / FPS)
    text = "\n".join(rec.notes)
    assert f"dropped {len(records)} damaged records" in text
    assert f"{len(records)} frames without a record" in text


def test_removed_records_and_a_csv_time_jump_are_gaps_not_shifts(tmp_path):
    n = 300
    ori, acc = spinning(n)
    path = write_take(tmp_path / "cut.gtake", ori, acc)
    start, size = record_span(path)
    data = path.read_bytes()
    path.write_bytes(data[:start + 120 * size] + data[start + 150 * size:])   # 30 whole records gone
    rec = load_imu_file(path)
    lost = (np.arange(n) >= 120) & (np.arange(n) < 150)
    assert len(rec) == n and (rec.missing_frames == lost).all() and not rec.valid[lost].any()
    assert np.abs(geodesic_angle(rec.ori[~lost], ori[~lost])).max() < 1e-6
    assert any("30 frames without a record in 1 gap" in note for note in rec.notes)

    csv = tmp_path / "cut.csv"
    write_csv(csv, ori, acc, time=True, rows=np.flatnonzero(~lost))
    rec = load_imu_file(csv)
    assert len(rec) == n and (rec.missing_frames == lost).all() and not rec.valid[lost].any()
    assert np.abs(geodesic_angle(rec.ori[~lost], ori[~lost])).max() < 1e-6


def test_mvnx_frames_missing_from_the_export_are_a_gap(tmp_path):
    n = 200
    ori, acc = spinning(n)
    lost = (np.arange(n) >= 50) & (np.arange(n) < 58)
    path = write_mvnx(tmp_path / "cut.mvnx", ori, acc, frames=np.flatnonzero(~lost))
    rec = load_imu_file(path)
    assert len(rec) == n and (rec.missing_frames == lost).all() and not rec.valid[lost].any()
    assert np.abs(geodesic_angle(rec.ori[~lost], ori[~lost])).max() < 1e-5


def test_a_damaged_take_bakes_with_real_timing_and_says_so(tiny_model, tmp_path):
    n = 240
    ori, acc = spinning(n)
    path = write_take(tmp_path / "hit.gtake", ori, acc)
    records = list(range(100, 112))
    flip_bits(path, records, 12)
    engine = Engine(tiny_model[0])
    solved = solve_take(path, engine, "offline")
    lost = np.isin(np.arange(n), records)
    assert len(solved) == n and (solved.missing == lost).all() and solved.filled[lost].all()
    assert any("dropped 12 damaged records" in note for note in solved.notes)
    assert any("12 frames without a record" in note for note in solved.notes)
    # the bake is the undamaged take with those frames held by the invalid-sample rule
    direct = engine.solve(ori, acc, ~lost[:, None].repeat(6, axis=1), mode="offline")
    assert np.abs(solved.pose - direct.pose).max() < 1e-5


def test_timestamps_beyond_plausible_are_one_error_naming_the_field(tmp_path):
    ori, acc = spinning(6)
    path = tmp_path / "jump.gtake"
    with TakeWriter(path, FPS, IMU_NAMES, calibration=identity_calibration(6), fsync_interval=0) as w:
        w.append_many(np.array([0, 1, 2, 3, 4, 1e9]) / FPS, matrix_to_quat(ori), acc)
    with pytest.raises(InputError, match="jump.gtake, field 't': the timestamps leave"):
        load_imu_file(path)


# -- invalid means invalid ------------------------------------------------------------------------
def write_csv(path, ori, acc, time=False, rows=None, quat=None, meta=("fps: 60",)):
    quat = matrix_to_quat(ori) if quat is None else quat
    cols = (["time"] if time else []) + [f"{s}_{f}" for s in IMU_NAMES for f in ("qw", "qx", "qy", "qz", "ax", "ay", "az")]
    lines = [f"# {m}" for m in meta] + [",".join(cols)]
    for t in (range(len(ori)) if rows is None else rows):
        cells = [f"{t / FPS:.6f}"] if time else []
        for s in range(6):
            cells += [f"{x:.9g}" for x in quat[t, s]] + [f"{x:.9g}" for x in acc[t, s]]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_zero_quaternions_are_missing_not_identity(tiny_model, tmp_path):
    n = 120
    ori, acc = spinning(n)
    quat = matrix_to_quat(ori)
    quat[30:80] = 0.0
    path = write_csv(tmp_path / "zeros.csv", ori, acc, quat=quat)
    rec = load_imu_file(path)
    zero = (np.arange(n) >= 30) & (np.arange(n) < 80)
    assert not rec.valid[zero].any() and rec.valid[~zero].all()
    assert any("300 zero quaternion" in note for note in rec.notes)
    solved = solve_take(path, Engine(tiny_model[0]), "offline")
    assert solved.filled[zero].all() and not solved.filled[~zero].any()


def bad_samples(n=40):
    """A take with one defect per kind, at (frame, slot): the cells that must come back missing."""
    ori, acc = spinning(n)
    quat = matrix_to_quat(ori)
    quat[5, 0] *= 1.3                       # clearly not unit
    quat[6, 1] = 0.0                        # zero
    quat[7, 2, 1] = np.nan
    acc[8, 3] = [100 * G, 0, 0]             # 100 g
    acc[9, 4, 2] = np.inf
    quat[10, 5] *= 1.01                     # within tolerance: still a sample
    want = np.zeros((n, 6), bool)
    want[[5, 6, 7, 8, 9], [0, 1, 2, 3, 4]] = True
    return ori, acc, quat, want


def test_invalid_samples_are_missing_in_the_take_csv_and_mvnx(tmp_path):
    ori, acc, quat, want = bad_samples()
    take = tmp_path / "bad.gtake"
    with TakeWriter(take, FPS, IMU_NAMES, calibration=identity_calibration(6), fsync_interval=0) as w:
        w.append_many(np.arange(len(ori)) / FPS, quat, acc)
    csv = write_csv(tmp_path / "bad.csv", ori, acc, quat=quat)
    mvnx = write_mvnx(tmp_path / "bad.mvnx", ori, acc, quat=quat)
    for path in (take, csv, mvnx):
        rec = load_imu_file(path)
        assert (rec.valid == ~want).all(), path.name
        text = "\n".join(rec.notes)
        assert "5 samples invalid" in text and "1 zero quaternion" in text and "acceleration over 16 g" in text


def test_dip_non_rotations_and_absurd_accelerations_are_missing(tmp_path):
    n = 20
    rng = np.random.default_rng(0)
    ori = np.tile(np.eye(3), (n, 17, 1, 1))
    acc = rng.normal(size=(n, 17, 3))
    ori[3, 7] *= 2.0                        # DIP sensor 7 -> slot 0: a scaled matrix is no rotation
    ori[4, 8, 0, 1] = np.nan                # slot 1
    acc[5, 11] = [0, 100 * G, 0]            # slot 2
    path = tmp_path / "s_01.pkl"
    path.write_bytes(pickle.dumps({"imu_ori": ori, "imu_acc": acc}, protocol=2))
    rec = load_imu_file(path)
    want = np.zeros((n, 6), bool)
    want[[3, 4, 5], [0, 1, 2]] = True
    assert (rec.valid == ~want).all()
    assert any("1 not a rotation" in note and "1 not finite" in note for note in rec.notes)


# -- one error, naming the field ------------------------------------------------------------------
@pytest.mark.parametrize("fps", [1e-300, 1e308, 0.5, 5000.0, float("nan")])
def test_take_header_fps_out_of_range_is_one_input_error(tiny_model, tmp_path, fps):
    ori, acc = spinning(30)
    path = write_take(tmp_path / "fps.gtake", ori, acc)
    set_header(path, fps=fps)
    for read in (load_imu_file, read_take, lambda p: solve_take(p, Engine(tiny_model[0]))):
        with pytest.raises(InputError, match="fps.gtake, field 'fps': .*(outside 1..1000 Hz|is not a number)"):
            read(path)


def test_csv_and_mvnx_frame_rates_are_checked(tmp_path):
    ori, acc = spinning(10)
    csv = write_csv(tmp_path / "f.csv", ori, acc, meta=("fps: 1e308",))
    with pytest.raises(InputError, match="f.csv, line 1, field 'fps': frame rate 1e\\+308 Hz is outside"):
        load_imu_file(csv)
    csv = write_csv(tmp_path / "t.csv", ori, acc, time=True, meta=())
    text = csv.read_text().splitlines()
    csv.write_text("\n".join([text[0]] + [f"{k * 1e-300!r}{line[line.index(','):]}" for k, line in
                                          enumerate(text[1:])]) + "\n")
    with pytest.raises(InputError, match="t.csv, field 'time': the time column's frame rate"):
        load_imu_file(csv)
    mvnx = write_mvnx(tmp_path / "f.mvnx", ori, acc, fps="1e-300")
    with pytest.raises(InputError, match="f.mvnx, field 'frameRate': frameRate 1e-300 Hz is outside"):
        load_imu_file(mvnx)


def test_a_deeply_nested_take_header_is_an_input_error(tmp_path):
    head = ('{"fps": 60, "x": ' + "[" * 100_000 + "]" * 100_000 + "}").encode()
    path = tmp_path / "deep.gtake"
    path.write_bytes(MAGIC + struct.pack("<II", 1, len(head)) + head + struct.pack("<I", zlib.crc32(head)))
    with pytest.raises(InputError, match="deep.gtake, field 'header': take header is not valid JSON"):
        load_imu_file(path)


def test_a_ground_truth_layout_without_gt_trans_is_an_input_error(tmp_path):
    path = tmp_path / "gt.gtake"
    with TakeWriter(path, FPS, IMU_NAMES, ground_truth=True, fsync_interval=0) as w:
        ori, acc = spinning(3)
        w.append_many(np.arange(3) / FPS, matrix_to_quat(ori), acc, None, np.tile(np.eye(3), (3, 24, 1, 1)),
                      np.zeros((3, 3)))
    fields = [f if f[0] != "gt_trans" else ["spare", "u1", [12]] for f in read_take(path).header["record_fields"]]
    set_header(path, record_fields=fields)
    with pytest.raises(InputError, match="gt.gtake, field 'record_fields': record layout lacks gt_trans"):
        load_imu_file(path)


@pytest.mark.parametrize("exc", [RecursionError("maximum recursion depth exceeded"), MemoryError(),
                                 ValueError("Maximum allowed size exceeded"), OverflowError("too big")])
def test_any_reader_failure_becomes_an_input_error_naming_the_file(tmp_path, monkeypatch, exc):
    from gaip_mocap.gaip_blender.importers import csv_imu

    def broken(path, sensor_map=None):
        raise exc

    monkeypatch.setattr(csv_imu, "load_csv", broken)
    path = tmp_path / "any.csv"
    path.write_text("x\n")
    with pytest.raises(InputError, match=f"any.csv: cannot read the file \\({type(exc).__name__}"):
        load_imu_file(path)


# -- a small MVNX writer: six sensors on their own segments, sensor = segment orientation ----------
def write_mvnx(path, ori, acc, frames=None, quat=None, fps=FPS):
    """ori/acc in the SMPL frame; quat (T,6,4) replaces the sensor quaternions as stored (SMPL frame)."""
    from gaip_mocap.gaip_blender.importers.mvnx import ZUP_TO_SMPL as m

    labels = ["LeftForeArm", "RightForeArm", "LeftLowerLeg", "RightLowerLeg", "Head", "Pelvis"]
    seg = matrix_to_quat(m.T @ ori @ m)
    sen = seg.copy() if quat is None else np.concatenate([quat[..., :1], quat[..., [3, 1, 2]]], axis=-1)
    with np.errstate(invalid="ignore"):
        sen_acc = acc @ m

    def fmt(a):
        return " ".join(f"{v:.9g}" for v in np.ravel(a))

    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<mvnx version="4" xmlns="http://www.xsens.com/mvn/mvnx">',
           f'<subject label="t" frameRate="{fps}" segmentCount="6">', "<segments>"]
    out += [f'<segment label="{s}" id="{i + 1}"/>' for i, s in enumerate(labels)]
    out += ["</segments>", "<sensors>"] + [f'<sensor label="{s}"/>' for s in labels] + ["</sensors>", "<frames>"]
    for t in (range(len(ori)) if frames is None else frames):
        out.append(f'<frame time="{round(t * 1000 / float(fps))}" index="{t}" type="normal">'
                   f"<orientation>{fmt(seg[t])}</orientation>"
                   f"<sensorFreeAcceleration>{fmt(sen_acc[t])}</sensorFreeAcceleration>"
                   f"<sensorOrientation>{fmt(sen[t])}</sensorOrientation></frame>")
    out += ["</frames>", "</subject>", "</mvnx>"]
    path.write_text("\n".join(out), encoding="utf-8")
    return path
