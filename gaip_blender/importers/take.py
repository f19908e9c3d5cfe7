"""Our take file (.gtake, docs/take-format.md) -> ImuRecording.

The take stores raw sensor quaternions (sensor -> sensor world) and free accelerations in the sensor
world. With a calibration the bone orientations are R_MB = R_GI R_IS R_BS and a_M = R_GI a_S - offset,
each calibration applying from its first frame on. Without one, `ori` is None (raw `quat` only).
The records keep their timestamps (`t`, seconds since the take start): load_imu_file places them on
the frame grid these give, so damaged or lost records leave missing frames, not a shift.
"""
import numpy as np

from ..errors import InputError
from ..rotations import quat_to_matrix
from .recording import ImuRecording
from .sensor_map import map_sensors


def _calibration_arrays(cal, n_sensors, path):
    try:
        if "R_GI_per_sensor" in cal:  # sensors with their own IMU world frames (calibration.to_dict)
            r_gi = np.asarray(cal["R_GI_per_sensor"], dtype=np.float64).reshape(n_sensors, 3, 3)
        else:
            r_gi = np.broadcast_to(np.asarray(cal.get("R_GI", np.eye(3)), dtype=np.float64).reshape(3, 3),
                                   (n_sensors, 3, 3))
        r_bs = np.asarray(cal.get("R_BS", [np.eye(3)] * n_sensors), dtype=np.float64).reshape(n_sensors, 3, 3)
        off = np.asarray(cal.get("acc_offset", [[0.0] * 3] * n_sensors), dtype=np.float64).reshape(n_sensors, 3)
    except (AttributeError, TypeError, ValueError) as exc:
        raise InputError(f"calibration is malformed ({exc})", path=path, field="calibration") from None
    return r_gi, r_bs, off


def apply_calibrations(quat, acc, calibrations, path):
    """(ori (T,S,3,3), acc (T,S,3)) in the model frame, or (None, None) when there is no calibration."""
    if not calibrations:
        return None, None
    n_frames, n_sensors = quat.shape[:2]
    r_is = quat_to_matrix(quat.astype(np.float64))
    ori = np.empty_like(r_is)
    acc_m = np.empty(acc.shape, np.float64)
    starts = [int(f) for f, _ in calibrations]
    if starts[0] > 0:
        raise InputError(f"the first calibration starts at frame {starts[0]}, frames before it cannot be "
                         "calibrated", path=path, field="calibration")
    bounds = starts[1:] + [n_frames]
    for (first, cal), stop in zip(calibrations, bounds):
        r_gi, r_bs, off = _calibration_arrays(cal, n_sensors, path)
        sl = slice(int(first), int(stop))
        ori[sl] = r_gi @ r_is[sl] @ r_bs
        acc_m[sl] = np.einsum("sij,tsj->tsi", r_gi, acc[sl].astype(np.float64)) - off
    return ori, acc_m


def load_take(path, sensor_map=None):
    from ..takefile import read_take  # the take module is optional for the other importers

    take = read_take(path)
    idx, lines = map_sensors(take.sensor_labels, path, sensor_map)
    ori, acc = apply_calibrations(take.quat, take.acc, take.calibrations, path)
    notes = []
    if take.recovered_bytes:
        notes.append(f"recovered an interrupted take: dropped {take.recovered_bytes} bytes of damaged tail")
    elif not take.complete:
        notes.append("the take has no end record (the recording was interrupted); every record in it is kept")
    if take.damaged_records:
        notes.append(f"dropped {take.damaged_records} damaged records")
    extra = [lab for i, lab in enumerate(take.sensor_labels) if i not in idx]
    if extra:
        notes.append(f"ignored sensors {extra}")
    if ori is None:
        notes.append("no calibration in the take: raw orientations only")
    return ImuRecording(
        path=str(path), name=str(take.metadata.get("name") or path.stem), fps=float(take.fps),
        acc=(acc if acc is not None else take.acc.astype(np.float64))[:, idx],
        valid=take.valid[:, idx].copy(), ori=None if ori is None else ori[:, idx],
        quat=take.quat[:, idx].astype(np.float64), calibrated=ori is not None, mapping=lines,
        gt_pose=None if take.gt_pose is None else np.asarray(take.gt_pose, np.float64),
        gt_trans=None if take.gt_trans is None else np.asarray(take.gt_trans, np.float64),
        timestamps=take.timestamps, notes=notes)
