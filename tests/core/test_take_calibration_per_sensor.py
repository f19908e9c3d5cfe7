"""A take whose calibration has one IMU world frame per sensor (`R_GI_per_sensor`, written by
calibration.to_dict when the sensors' R_GI differ) imports to the true model-frame motion."""
import numpy as np

from gaip_mocap.gaip_blender.calibration import Calibration
from gaip_mocap.gaip_blender.devices.simulator import random_rotations
from gaip_mocap.gaip_blender.importers import load_imu_file
from gaip_mocap.gaip_blender.rotations import geodesic_angle, matrix_to_quat
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.takefile import TakeWriter
from test_calibration import smooth_motion


def test_per_sensor_world_frames_are_applied(tmp_path):
    rng = np.random.default_rng(7)
    r_gi, r_bs = random_rotations(rng, 6), random_rotations(rng, 6)
    offset = rng.normal(scale=0.1, size=(6, 3))
    cal = Calibration(IMU_NAMES, r_gi, r_bs, offset, held=tuple(range(6)))
    d = cal.to_dict()
    assert "R_GI_per_sensor" in d
    assert np.degrees(geodesic_angle(r_gi, r_gi[0][None])).max() > 10   # one 3x3 would be wrong
    ori_m, acc_m = smooth_motion(T=90)
    # raw readings the calibration maps back: R_IS = R_GI^T R_MB R_BS^T, a_I = R_GI^T (a_M + offset)
    r_is = np.swapaxes(r_gi, -1, -2) @ ori_m @ np.swapaxes(r_bs, -1, -2)
    a_i = np.einsum("sji,tsj->tsi", r_gi, acc_m + offset)
    path = tmp_path / "per_sensor.gtake"
    with TakeWriter(path, 60, IMU_NAMES, calibration=d) as w:
        w.append_many(np.arange(90) / 60, matrix_to_quat(r_is), a_i)
    rec = load_imu_file(path)
    assert rec.calibrated
    assert np.degrees(geodesic_angle(rec.ori, ori_m)).max() < 0.01
    assert np.abs(rec.acc - acc_m).max() < 1e-4
