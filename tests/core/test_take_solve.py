"""take_solve: the bpy-free half of baking (import, resample to the model rate, solve)."""
import numpy as np
import pytest

from onnx_fixture import random_take, tiny_model  # noqa: F401
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_rotation, geodesic_angle, matrix_to_quat
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.take_solve import resample_imu, solve_take, take_name
from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration


def spinning(num, fps):
    """Every sensor turns about y at 1 rad/s; acceleration grows linearly with time."""
    t = np.arange(num) / fps
    ori = np.broadcast_to(axis_rotation("Y", t)[:, None], (num, 6, 3, 3)).copy()
    acc = np.broadcast_to(t[:, None, None], (num, 6, 3)).copy()
    return ori, acc


def test_resampling_120_to_60_keeps_the_motion_and_the_validity_rule():
    ori, acc = spinning(241, 120.0)
    valid = np.ones((241, 6), bool)
    valid[101, 2] = False  # an odd source frame: lands between output frames 50 and 51
    ori[101, 2] = np.nan
    o, a, v = resample_imu(ori, acc, valid, 120.0, 60.0)
    assert o.shape == (121, 6, 3, 3) and a.shape == (121, 6, 3)
    want, want_acc = spinning(121, 60.0)
    assert np.abs(geodesic_angle(o, want)).max() < 1e-9 and np.allclose(a, want_acc)
    assert v.sum() == v.size  # odd frames are not used at an exact 2:1 ratio
    o, a, v = resample_imu(ori, acc, valid, 100.0, 60.0)  # now frame 101 is a neighbour of output frames
    assert not v.all() and np.isfinite(o).all()
    hit = np.flatnonzero(~v[:, 2])
    assert hit.size and all(abs(k * 100.0 / 60.0 - 101) < 1 for k in hit)


def test_a_rate_within_one_percent_is_used_as_is():
    ori, acc = spinning(30, 60.3)
    o, a, v = resample_imu(ori, acc, np.ones((30, 6), bool), 60.3, 60.0)
    assert o is ori and a is acc


def write(path, ori, acc, fps, calibrated=True):
    cal = identity_calibration(6) if calibrated else None
    with TakeWriter(path, fps, IMU_NAMES, calibration=cal) as w:
        w.append_many(np.arange(len(ori)) / fps, matrix_to_quat(ori), acc)
    return path


def test_solve_take_resamples_and_names_the_take(tiny_model, tmp_path):
    engine = Engine(tiny_model[0])
    ori, acc = random_take(120, 3)
    path = write(tmp_path / "dance 01.gtake", ori, acc, 120.0)
    solved = solve_take(path, engine, "online")
    assert solved.name == "dance 01" and solved.fps == 60.0 and solved.source_fps == 120.0
    assert len(solved) == 60 and any("resampled" in n for n in solved.notes)
    direct = engine.solve_online(ori[::2], acc[::2])
    assert np.abs(solved.pose - direct).max() < 1e-5


def test_uncalibrated_take_is_a_clear_error(tiny_model, tmp_path):
    ori, acc = random_take(20, 1)
    path = write(tmp_path / "raw.gtake", ori, acc, 60.0, calibrated=False)
    with pytest.raises(InputError, match=r"raw\.gtake.*calibrat"):
        solve_take(path, Engine(tiny_model[0]), "offline")


def test_take_name_is_cut_to_63_bytes_without_breaking_characters():
    name = take_name("/x/" + "é" * 40 + ".gtake")
    assert len(name.encode()) <= 63 and name == "é" * 31
