"""IMU file importers: take, DIP pickle (restricted), Xsens MVNX, CSV; slot mapping and refusals."""
import os
import pickle

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.importers import load_imu_file
from gaip_mocap.gaip_blender.importers.mvnx import ZUP_TO_SMPL, zup_rot_to_smpl, zup_vec_to_smpl
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, matrix_to_quat, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from onnx_fixture import random_take, tiny_model  # noqa: F401 (tiny_model is a fixture)


def rand_rot(rng, shape):
    return axis_angle_to_matrix(rng.normal(size=shape + (3,)))


# -- take ---------------------------------------------------------------------------------------
def write_take(path, labels, quat, acc, calibration=None, gt=None):
    from gaip_mocap.gaip_blender.takefile import TakeWriter

    with TakeWriter(path, 60, labels, calibration=calibration, ground_truth=gt is not None) as w:
        t = np.arange(len(quat)) / 60
        w.append_many(t, quat, acc, None, *(gt if gt is not None else (None, None)))


def test_take_maps_labels_and_applies_calibration(tmp_path):
    rng = np.random.default_rng(0)
    labels = ["Head", "LeftForeArm", "r_forearm", "LeftLowerLeg", "Hips", "right_lower_leg", "chest"]
    n = 12
    quat = matrix_to_quat(rand_rot(rng, (n, 7))).astype(np.float32)
    acc = rng.normal(size=(n, 7, 3)).astype(np.float32)
    r_gi = rand_rot(rng, ())
    r_bs = rand_rot(rng, (7,))
    offset = rng.normal(size=(7, 3))
    cal = {"method": "test", "R_GI": r_gi.tolist(), "R_BS": r_bs.tolist(), "acc_offset": offset.tolist()}
    gt_pose = rand_rot(rng, (n, 24)).astype(np.float32)
    gt_trans = rng.normal(size=(n, 3)).astype(np.float32)
    path = tmp_path / "a.gtake"
    write_take(path, labels, quat, acc, cal, (gt_pose, gt_trans))
    rec = load_imu_file(path)
    order = [1, 2, 3, 5, 0, 4]  # TransPose slots in this file's sensor order
    assert [line.split(" <- ")[0] for line in rec.mapping] == list(IMU_NAMES)
    assert rec.mapping[4] == "head <- Head (sensor 0)" and "chest" in " ".join(rec.notes)
    expect = r_gi @ quat_to_matrix(quat[:, order].astype(np.float64)) @ r_bs[order]
    assert np.allclose(rec.ori, expect, atol=1e-6)
    expect_acc = np.einsum("ij,tsj->tsi", r_gi, acc[:, order]) - offset[order]
    assert np.allclose(rec.acc, expect_acc, atol=1e-5)
    assert rec.calibrated and rec.fps == 60 and rec.valid.all()
    assert np.allclose(rec.gt_pose, gt_pose) and np.allclose(rec.gt_trans, gt_trans)


def test_take_without_calibration_keeps_raw_only(tmp_path):
    ori, acc = random_take(5)
    path = tmp_path / "raw.gtake"
    write_take(path, IMU_NAMES, matrix_to_quat(ori), acc)
    rec = load_imu_file(path)
    assert rec.ori is None and not rec.calibrated and rec.quat.shape == (5, 6, 4)
    with pytest.raises(InputError, match="calibrat"):
        rec.require_calibrated()


def test_take_lacking_a_slot_is_refused(tmp_path):
    ori, acc = random_take(5)
    labels = list(IMU_NAMES[:4]) + ["neck", "pelvis"]
    path = tmp_path / "nohead.gtake"
    write_take(path, labels, matrix_to_quat(ori), acc)
    with pytest.raises(InputError, match="no sensor for slot\\(s\\) head") as exc:
        load_imu_file(path)
    assert "nohead.gtake" in str(exc.value)
    rec = load_imu_file(path, sensor_map={"head": "neck"})  # a user map can fill it
    assert rec.mapping[4] == "head <- neck (sensor 4)"


# -- DIP pickle ---------------------------------------------------------------------------------
def dip_dict(n=20, seed=1):
    rng = np.random.default_rng(seed)
    return {"imu_ori": rand_rot(rng, (n, 17)).astype(np.float32), "imu_acc": rng.normal(size=(n, 17, 3)),
            "gt": rng.normal(scale=0.3, size=(n, 72)), "imu": np.zeros((n, 17, 12)), "note": ["x", 1]}


def test_dip_pickle_picks_the_six_sensors(tmp_path):
    data = dip_dict()
    data["imu_acc"][3, 11] = np.nan  # left lower leg
    path = tmp_path / "s_01_01.pkl"
    path.write_bytes(pickle.dumps(data, protocol=2))
    rec = load_imu_file(path)
    six = [7, 8, 11, 12, 0, 2]
    assert np.allclose(rec.ori, data["imu_ori"][:, six])
    assert np.allclose(rec.acc[~np.isnan(rec.acc)], data["imu_acc"][:, six][~np.isnan(rec.acc)])
    assert not rec.valid[3, 2] and rec.valid.sum() == 20 * 6 - 1
    assert np.allclose(rec.gt_pose, axis_angle_to_matrix(data["gt"].reshape(20, 24, 3)))
    assert rec.mapping[2] == "left_lower_leg <- l_lower_leg (DIP-IMU sensor 11)"
    assert rec.fps == 60 and rec.calibrated


def test_totalcapture_pickle_reorders(tmp_path):
    rng = np.random.default_rng(2)
    data = {"ori": rand_rot(rng, (8, 6)), "acc": rng.normal(size=(8, 6, 3)), "gt": np.zeros((8, 72))}
    path = tmp_path / "s1_acting1.pkl"
    path.write_bytes(pickle.dumps(data))
    rec = load_imu_file(path)
    assert np.allclose(rec.ori, data["ori"][:, [2, 3, 0, 1, 4, 5]])
    assert rec.mapping[0].startswith("left_forearm <- L_LowArm")


class _CreatesFile:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


class _RunsShell:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


@pytest.mark.parametrize("payload", [_CreatesFile, _RunsShell])
def test_crafted_pickle_runs_nothing(tmp_path, payload):
    target = tmp_path / "pwned.txt"
    data = dip_dict(4)
    data["imu_acc"] = payload(str(target))
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(data, protocol=2))
    # the payload is real: plain pickle would create the file
    control = tmp_path / "control.txt"
    pickle.loads(pickle.dumps(payload(str(control)), protocol=2))
    assert control.exists()
    with pytest.raises(InputError, match="refused to load.*(open|system).*not run") as exc:
        load_imu_file(path)
    assert "evil.pkl" in str(exc.value)
    assert not target.exists()


def test_broken_and_short_pickles_are_clear_errors(tmp_path):
    good = pickle.dumps(dip_dict(4), protocol=2)
    path = tmp_path / "cut.pkl"
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(InputError, match="not a readable pickle"):
        load_imu_file(path)
    data = dip_dict(4)
    data["imu_ori"], data["imu_acc"] = data["imu_ori"][:, :5], data["imu_acc"][:, :5]
    path.write_bytes(pickle.dumps(data))
    with pytest.raises(InputError, match="slot\\(s\\) left_forearm"):
        load_imu_file(path)


# -- Xsens MVNX ---------------------------------------------------------------------------------
SEGMENTS = ["Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "RightShoulder", "RightUpperArm",
            "RightForeArm", "RightHand", "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
            "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe", "LeftUpperLeg", "LeftLowerLeg",
            "LeftFoot", "LeftToe"]
SENSORS = ["Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
           "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand", "RightUpperLeg", "RightLowerLeg",
           "RightFoot", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot"]
SIX_LABELS = ["LeftForeArm", "RightForeArm", "LeftLowerLeg", "RightLowerLeg", "Head", "Pelvis"]


def fmt(arr):
    return " ".join(f"{v:.9f}" for v in np.ravel(arr))


def write_mvnx(path, bone_smpl, acc_smpl, mount, sensors=SENSORS, fps=60):
    """bone_smpl (T,6,3,3) wanted SMPL-frame bone orientations; mount (6,3,3) sensor-in-bone offsets."""
    m = ZUP_TO_SMPL
    n = len(bone_smpl)
    seg_q = np.tile([1.0, 0, 0, 0], (n, len(SEGMENTS), 1))
    sen_q = np.tile([1.0, 0, 0, 0], (n, len(sensors), 1))
    sen_a = np.zeros((n, len(sensors), 3))
    for k, lab in enumerate(SIX_LABELS):
        seg_x = m.T @ bone_smpl[:, k] @ m  # Xsens frame
        seg_q[:, SEGMENTS.index(lab)] = matrix_to_quat(seg_x)
        if lab in sensors:
            sen_q[:, sensors.index(lab)] = matrix_to_quat(seg_x @ mount[k].T)
            sen_a[:, sensors.index(lab)] = acc_smpl[:, k] @ m  # = m.T @ a
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<mvnx version="4" xmlns="http://www.xsens.com/mvn/mvnx">',
           f'<subject label="test" frameRate="{fps}" segmentCount="23">', "<segments>"]
    out += [f'<segment label="{s}" id="{i + 1}"><points/></segment>' for i, s in enumerate(SEGMENTS)]
    out += ["</segments>", "<sensors>"] + [f'<sensor label="{s}"/>' for s in sensors] + ["</sensors>"]
    out += ['<frames segmentCount="23">']
    for kind in ("identity", "tpose", "tpose-isb"):
        out.append(f'<frame time="0" index="" type="{kind}"><orientation>{fmt(np.tile([1.0, 0, 0, 0], 23))}'
                   f'</orientation><position>{fmt(np.zeros(69))}</position></frame>')
    for t in range(n):
        out.append(f'<frame time="{round(t * 1000 / fps)}" index="{t}" type="normal">'
                   f"<orientation>{fmt(seg_q[t])}</orientation><position>{fmt(np.zeros(69))}</position>"
                   f"<sensorFreeAcceleration>{fmt(sen_a[t])}</sensorFreeAcceleration>"
                   f"<sensorOrientation>{fmt(sen_q[t])}</sensorOrientation></frame>")
    out += ["</frames>", "</subject>", "</mvnx>"]
    path.write_text("\n".join(out), encoding="utf-8")


def test_zup_conversion_is_geometric():
    assert np.allclose(zup_vec_to_smpl(np.array([0, 0, 1.0])), [0, 1, 0])  # up stays up
    assert np.allclose(zup_vec_to_smpl(np.array([1.0, 0, 0])), [0, 0, 1])  # forward -> +z
    assert np.allclose(zup_vec_to_smpl(np.array([0, 1.0, 0])), [1, 0, 0])  # left -> +x
    assert np.isclose(np.linalg.det(ZUP_TO_SMPL), 1.0)
    # a 30 degree turn about Xsens' vertical is a 30 degree turn about SMPL's vertical
    turn = zup_rot_to_smpl(axis_angle_to_matrix(np.array([0, 0, np.radians(30)])))
    assert np.allclose(turn, axis_angle_to_matrix(np.array([0, np.radians(30), 0])))


def test_mvnx_sensors_calibrated_to_bones(tmp_path):
    rng = np.random.default_rng(3)
    ori, acc = random_take(40, seed=3)
    mount = rand_rot(rng, (6,))
    path = tmp_path / "walk.mvnx"
    write_mvnx(path, ori, acc, mount)
    rec = load_imu_file(path)
    assert rec.fps == 60 and len(rec) == 40 and rec.calibrated
    assert rec.mapping[0] == "left_forearm <- LeftForeArm (sensor 9)"
    assert np.allclose(rec.ori, ori, atol=1e-6)
    assert np.allclose(rec.acc, acc, atol=1e-6)
    assert np.allclose(quat_to_matrix(rec.quat), zup_rot_to_smpl(quat_to_matrix(
        matrix_to_quat(ZUP_TO_SMPL.T @ ori @ ZUP_TO_SMPL @ np.swapaxes(mount, -1, -2)))), atol=1e-6)
    assert np.allclose(rec.timestamps[:3], [0, 0.017, 0.033])


def test_mvnx_without_a_lower_leg_sensor_is_refused(tmp_path):
    ori, acc = random_take(5)
    sensors = [s for s in SENSORS if s != "LeftLowerLeg"]
    path = tmp_path / "nolleg.mvnx"
    write_mvnx(path, ori, acc, np.tile(np.eye(3), (6, 1, 1)), sensors=sensors)
    with pytest.raises(InputError, match="left_lower_leg"):
        load_imu_file(path)


def test_mvnx_broken_xml_names_line(tmp_path):
    ori, acc = random_take(5)
    path = tmp_path / "cut.mvnx"
    write_mvnx(path, ori, acc, np.tile(np.eye(3), (6, 1, 1)))
    text = path.read_text().splitlines()
    path.write_text("\n".join(text[:-8]))
    with pytest.raises(InputError, match="cut.mvnx, line \\d+: not well-formed"):
        load_imu_file(path)


# -- CSV ----------------------------------------------------------------------------------------
def write_csv(path, ori, acc, labels=IMU_NAMES, meta=("fps: 60",), time=False, valid=None):
    quat = matrix_to_quat(ori)
    cols = (["time"] if time else []) + [f"{lab}_{f}" for lab in labels
                                          for f in ("qw", "qx", "qy", "qz", "ax", "ay", "az", "valid")]
    rows = []
    for t in range(len(ori)):
        row = [f"{t / 60:.6f}"] if time else []
        for s in range(6):
            v = 1 if valid is None else int(valid[t, s])
            row += [f"{x:.9f}" for x in quat[t, s]] + [f"{x:.9f}" for x in acc[t, s]] + [str(v)]
        rows.append(",".join(row))
    path.write_text("\n".join([f"# {m}" for m in meta] + [",".join(cols)] + rows) + "\n")


def test_csv_roundtrip_with_aliases(tmp_path):
    ori, acc = random_take(30, seed=4)
    labels = ["LeftForeArm", "RightForeArm", "LeftShin", "RightShin", "Head", "Hips"]
    valid = np.ones((30, 6), bool)
    valid[7, 3] = False
    path = tmp_path / "rec.csv"
    write_csv(path, ori, acc, labels, valid=valid)
    rec = load_imu_file(path)
    assert np.allclose(rec.ori, ori, atol=1e-7) and np.allclose(rec.acc, acc, atol=1e-7)
    assert rec.fps == 60 and rec.valid.sum() == 179 and not rec.valid[7, 3]
    assert rec.mapping[2] == "left_lower_leg <- LeftShin (column group 2)"


def test_csv_fps_from_time_and_zup(tmp_path):
    ori, acc = random_take(10, seed=5)
    m = ZUP_TO_SMPL
    path = tmp_path / "zup.csv"
    write_csv(path, m.T @ ori @ m, acc @ m, meta=("frame: zup",), time=True)
    rec = load_imu_file(path)
    assert rec.fps == pytest.approx(60, rel=1e-3)
    assert np.allclose(rec.ori, ori, atol=1e-7) and np.allclose(rec.acc, acc, atol=1e-7)


def test_csv_errors_name_line_and_field(tmp_path):
    ori, acc = random_take(4)
    path = tmp_path / "bad.csv"
    write_csv(path, ori, acc)
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[4] = "oops"
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines))
    with pytest.raises(InputError, match="bad.csv, line 4, field 'left_forearm_ax'"):
        load_imu_file(path)
    write_csv(path, ori, acc, labels=["a", "b", "c", "d", "head", "pelvis"])
    with pytest.raises(InputError, match="left_forearm, right_forearm, left_lower_leg, right_lower_leg"):
        load_imu_file(path)


def test_csv_empty_cell_is_a_missing_sample(tmp_path):
    ori, acc = random_take(4)
    path = tmp_path / "gap.csv"
    write_csv(path, ori, acc)
    lines = path.read_text().splitlines()
    cells = lines[2].split(",")
    cells[0] = ""
    lines[2] = ",".join(cells)
    path.write_text("\n".join(lines))
    rec = load_imu_file(path)
    from gaip_mocap.gaip_blender.sample_fill import invalid_mask

    bad = invalid_mask(rec.ori, rec.acc, rec.valid)
    assert bad[0, 0] and bad.sum() == 1


def test_unknown_extension_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unsupported IMU file type '.bvh'"):
        load_imu_file(tmp_path / "x.bvh")
    with pytest.raises(InputError, match="file not found"):
        load_imu_file(tmp_path / "x.csv")


def test_imported_recording_runs_through_engine(tmp_path, tiny_model):
    from gaip_mocap.gaip_blender.engine import Engine

    ori, acc = random_take(50, seed=6)
    path = tmp_path / "e.csv"
    write_csv(path, ori, acc)
    rec = load_imu_file(path)
    sol = Engine(*tiny_model).solve(rec.require_calibrated(), rec.acc, rec.valid)
    assert sol.pose.shape == (50, 24, 3, 3) and not sol.filled.any()
