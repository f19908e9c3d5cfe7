"""CSV six-IMU recordings -> ImuRecording. Columns (docs/importers.md):

    # fps: 60            optional comment lines before the header ("key: value")
    # frame: smpl        smpl (default; +y up, +z forward) or zup (Xsens-style x fwd, y left, z up)
    time,left_forearm_qw,left_forearm_qx,left_forearm_qy,left_forearm_qz,left_forearm_ax,...,pelvis_valid

Per sensor: `<label>_qw,_qx,_qy,_qz` (calibrated bone orientation, unit quaternion w,x,y,z),
`<label>_ax,_ay,_az` (free acceleration, m/s^2, gravity removed, world frame) and optionally
`<label>_valid` (1/0). Labels are the six slot names or any alias (sensor_map.ALIASES), e.g.
LeftForeArm. `time` (seconds) is optional when `# fps:` is given; with it, rows are keyed at their
time (a jump in time leaves missing frames). An empty cell is a missing sample.
"""
import csv
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rotations import quat_to_matrix
from .mvnx import zup_rot_to_smpl, zup_vec_to_smpl
from .recording import ImuRecording, check_fps
from .sensor_map import map_sensors
from .timing import since_first

FIELDS = ("qw", "qx", "qy", "qz", "ax", "ay", "az")


def _read_rows(path):
    meta, lines = {}, []
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            for n, line in enumerate(f, start=1):
                if not lines and line.startswith("#"):
                    key, _, value = line[1:].partition(":")
                    meta[key.strip().lower()] = (value.strip(), n)
                    continue
                if line.strip():
                    lines.append((n, line))
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason})", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    if not lines:
        raise InputError("no header row", path=path)
    rows = list(csv.reader([text for _, text in lines]))
    return meta, rows[0], rows[1:], [n for n, _ in lines[1:]], lines[0][0]


def load_csv(path, sensor_map=None):
    meta, header, rows, line_nos, header_line = _read_rows(path)
    header = [h.strip() for h in header]
    col = {h: i for i, h in enumerate(header)}
    labels = []
    for h in header:
        base, _, fld = h.rpartition("_")
        if fld == "qw" and base and base not in labels:
            labels.append(base)
    idx, lines = map_sensors(labels, path, sensor_map, source="column group")
    slots = [labels[i] for i in idx]
    for lab in slots:
        for fld in FIELDS:
            if f"{lab}_{fld}" not in col:
                raise InputError(f"missing column {lab}_{fld}", path=path, line=header_line, field=f"{lab}_{fld}")
    num = len(rows)
    if num == 0:
        raise InputError("no data rows", path=path)
    data = np.full((num, 6, 7), np.nan)
    valid = np.ones((num, 6), bool)
    times = np.full(num, np.nan) if "time" in col else None
    for r, (row, line) in enumerate(zip(rows, line_nos)):
        if len(row) != len(header):
            raise InputError(f"{len(row)} cells, the header has {len(header)}", path=path, line=line)
        try:
            if times is not None:
                times[r] = float(row[col["time"]])
            for s, lab in enumerate(slots):
                for k, fld in enumerate(FIELDS):
                    cell = row[col[f"{lab}_{fld}"]].strip()
                    data[r, s, k] = float(cell) if cell else np.nan
                vcol = col.get(f"{lab}_valid")
                if vcol is not None:
                    valid[r, s] = row[vcol].strip() not in ("0", "false", "False", "")
        except ValueError as exc:
            bad = next((h for h, c in zip(header, row) if not _is_number(c)), None)
            raise InputError(f"not a number ({exc})", path=path, line=line, field=bad) from None
    fps = _fps(meta, times, path)
    quat = data[..., :4]
    acc = data[..., 4:]
    ori = quat_to_matrix(quat)  # NaN quaternions stay NaN; zero ones are marked invalid by conform
    frame = meta.get("frame", ("smpl", None))[0].lower()
    notes = []
    if frame == "zup":
        ori, acc = zup_rot_to_smpl(ori), zup_vec_to_smpl(acc)
        notes.append("converted z-up to SMPL y-up")
    elif frame != "smpl":
        raise InputError(f"unknown frame {frame!r} (smpl or zup)", path=path, line=meta["frame"][1], field="frame")
    return ImuRecording(path=str(path), name=Path(path).stem, fps=fps, acc=acc, valid=valid, ori=ori,
                        quat=quat, calibrated=True, mapping=lines,
                        timestamps=None if times is None else since_first(times), notes=notes)


def _is_number(cell):
    try:
        float(cell.strip() or "nan")
        return True
    except ValueError:
        return False


def _fps(meta, times, path):
    if "fps" in meta:
        value, line = meta["fps"]
        return check_fps(value, path, line=line)
    if times is not None and len(times) > 1 and np.isfinite(times).all():
        with np.errstate(divide="ignore", over="ignore"):
            fps = 1.0 / np.median(np.diff(times))
        return check_fps(fps, path, field="time", what="the time column's frame rate")
    raise InputError("no frame rate: add a '# fps: 60' line or a time column", path=path)
