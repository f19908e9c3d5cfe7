"""Xsens MVNX (MVN's XML export) -> ImuRecording.

Read: `subject@frameRate`, the `<segments>` and `<sensors>` label lists, and per `type="normal"` frame
`time` (ms), `orientation` (segments x w,x,y,z), `sensorOrientation` (sensors x w,x,y,z) and
`sensorFreeAcceleration` (sensors x 3, m/s^2, gravity removed). Reference frames (`identity`,
`tpose`, `tpose-isb`) are skipped. The file is parsed incrementally (bounded memory). Frames are keyed
at their `time`, so frames missing from the export leave missing frames, not a shift.

Frames: Xsens' global frame is z-up (x forward/north, y left/west, z up); SMPL's is y-up (x left,
y up, z forward). v_smpl = M v_xsens and R_smpl = M R_xsens M^T with M = [[0,1,0],[0,0,1],[1,0,0]].
Calibration: Xsens stores each sensor's own orientation and the orientation of the segment it sits on
(sensor labels equal segment labels). The sensor-to-segment offset R_off = R_sensor^T R_segment is
averaged over the first CALIBRATION_FRAMES frames; the bone orientation fed to the model is
R_sensor R_off, i.e. the IMU reading with a fixed mounting offset, not Xsens' own fused pose. Xsens
segment axes are aligned with the global axes in its identity T-pose, like SMPL's bones in its rest
T-pose, so no further per-bone rotation is needed. No ground-truth SMPL pose is derived from the
segments (that would be a retarget from Xsens' 23-segment skeleton).
"""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rotations import orthonormalize, quat_to_matrix
from ..sample_fill import QUAT_TOL
from ..skeleton import IMU_NAMES
from .recording import ImuRecording, check_fps
from .sensor_map import map_sensors
from .timing import since_first

ZUP_TO_SMPL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
CALIBRATION_FRAMES = 150


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _floats(elem, count, path, frame, field):
    text = (elem.text or "").split() if elem is not None else []
    if len(text) != count:
        raise InputError(f"expected {count} numbers, found {len(text)}", path=path, frame=frame, field=field)
    try:
        return np.array(text, dtype=np.float64)
    except ValueError:
        raise InputError("not a number", path=path, frame=frame, field=field) from None


def parse_mvnx(path):
    """Raw arrays in Xsens' frame: dict fps, segments, sensors, time (T,), seg_quat (T,G,4),
    sensor_quat (T,S,4), sensor_acc (T,S,3)."""
    fps, segments, sensors = None, [], []
    times, seg_q, sen_q, sen_a = [], [], [], []
    frame_no = 0
    try:
        for event, elem in ET.iterparse(str(path), events=("end",)):
            tag = _local(elem.tag)
            if tag == "segment" and elem.get("label") is not None:
                segments.append(elem.get("label"))
            elif tag == "sensor" and elem.get("label") is not None:
                sensors.append(elem.get("label"))
            elif tag == "subject":
                fps = elem.get("frameRate")
            elif tag == "frame":
                if elem.get("type", "normal") == "normal":
                    parts = {_local(c.tag): c for c in elem}
                    if "sensorOrientation" not in parts or "sensorFreeAcceleration" not in parts:
                        raise InputError("frame has no sensorOrientation/sensorFreeAcceleration: export the "
                                         "MVNX with sensor data enabled", path=path, frame=frame_no)
                    g, s = len(segments), len(sensors)
                    try:
                        times.append(float(elem.get("time", "nan")))
                    except ValueError:  # found by fuzzing
                        raise InputError(f"frame time {elem.get('time')!r} is not a number", path=path,
                                         frame=frame_no, field="time") from None
                    seg_q.append(_floats(parts.get("orientation"), 4 * g, path, frame_no, "orientation"))
                    sen_q.append(_floats(parts["sensorOrientation"], 4 * s, path, frame_no, "sensorOrientation"))
                    sen_a.append(_floats(parts["sensorFreeAcceleration"], 3 * s, path, frame_no,
                                         "sensorFreeAcceleration"))
                    frame_no += 1
                elem.clear()
            elif tag == "frames":
                elem.clear()
    except ET.ParseError as exc:
        line = exc.position[0] if getattr(exc, "position", None) else None
        raise InputError(f"not well-formed XML ({exc})", path=path, line=line) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    except LookupError as exc:  # the XML declaration names an unknown encoding (found by fuzzing)
        raise InputError(f"not readable XML ({exc})", path=path) from None
    if fps is None:
        raise InputError("no subject frameRate", path=path, field="frameRate")
    fps = check_fps(fps, path, field="frameRate", what="frameRate")
    if not sensors:
        raise InputError("the file lists no sensors", path=path, field="sensors")
    if not times:
        raise InputError("the file has no normal frames", path=path)
    return {"fps": fps, "segments": segments, "sensors": sensors, "time": np.array(times) / 1000.0,
            "seg_quat": np.array(seg_q).reshape(len(times), len(segments), 4),
            "sensor_quat": np.array(sen_q).reshape(len(times), len(sensors), 4),
            "sensor_acc": np.array(sen_a).reshape(len(times), len(sensors), 3)}


def _unit(quat):
    with np.errstate(invalid="ignore", over="ignore"):
        return np.abs(np.linalg.norm(quat, axis=-1) - 1.0) <= QUAT_TOL


def zup_rot_to_smpl(rot):
    with np.errstate(invalid="ignore", over="ignore"):  # inf * 0: an invalid sample stays invalid
        return ZUP_TO_SMPL @ rot @ ZUP_TO_SMPL.T


def zup_vec_to_smpl(vec):
    with np.errstate(invalid="ignore", over="ignore"):
        return vec @ ZUP_TO_SMPL.T


def load_mvnx(path, sensor_map=None):
    raw = parse_mvnx(path)
    idx, lines = map_sensors(raw["sensors"], path, sensor_map)
    r_sensor = quat_to_matrix(raw["sensor_quat"][:, idx])  # (T,6,3,3) Xsens frame
    acc = zup_vec_to_smpl(raw["sensor_acc"][:, idx])
    valid = np.ones(acc.shape[:2], bool)  # NaN and zero quaternions are marked by conform
    notes = ["converted Xsens z-up to SMPL y-up (x<-y, y<-z, z<-x)"]
    seg_of = {lab: i for i, lab in enumerate(raw["segments"])}
    labels = [raw["sensors"][i] for i in idx]
    ori = None
    if all(lab in seg_of for lab in labels) and raw["seg_quat"].shape[1]:
        r_seg = quat_to_matrix(raw["seg_quat"][:, [seg_of[lab] for lab in labels]])
        n = min(CALIBRATION_FRAMES, len(r_sensor))
        with np.errstate(invalid="ignore", over="ignore"):
            rel = np.swapaxes(r_sensor[:n], -1, -2) @ r_seg[:n]
        ok = np.isfinite(rel).all(axis=(-1, -2))  # NaN/inf orientations would stop the SVD (found by fuzzing)
        for q in (raw["sensor_quat"][:n, idx], raw["seg_quat"][:n, [seg_of[lab] for lab in labels]]):
            ok &= _unit(q)  # a zero or scaled quaternion is an invalid sample, not a calibration pose
        if not ok.any(axis=0).all():
            slot = IMU_NAMES[int(np.flatnonzero(~ok.any(axis=0))[0])]
            raise InputError(f"no valid sensor and segment orientation in the first {n} frames to calibrate "
                             f"with", path=path, field=slot)
        r_off = orthonormalize(np.where(ok[..., None, None], rel, 0.0).sum(axis=0) / ok.sum(axis=0)[:, None, None])
        ori = zup_rot_to_smpl(r_sensor @ r_off)
        notes.append(f"calibrated with the sensor-to-segment offsets of the first {n} frames")
    else:
        notes.append("sensors without a segment of the same label: raw orientations only")
    quat_smpl = raw["sensor_quat"][:, idx].copy()
    quat_smpl[..., 1:] = quat_smpl[..., [2, 3, 1]]  # same change of frame, on the quaternion's vector part
    return ImuRecording(path=str(path), name=Path(path).stem, fps=raw["fps"], acc=acc, valid=valid,
                        ori=ori, quat=quat_smpl, calibrated=ori is not None, mapping=lines,
                        timestamps=since_first(raw["time"]), notes=notes)
