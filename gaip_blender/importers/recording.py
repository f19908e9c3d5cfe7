"""ImuRecording: what every importer returns (contract in docs/dev-interfaces.md)."""
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

FPS_MIN, FPS_MAX = 1.0, 1000.0  # Hz: what a body-worn IMU recording can plausibly run at


@dataclass
class ImuRecording:
    path: str
    name: str
    fps: float
    acc: np.ndarray  # (T,6,3) free acceleration m/s^2, SMPL frame when calibrated
    valid: np.ndarray  # (T,6) bool; sample_fill also rejects NaN / out-of-range samples later
    ori: object = None  # (T,6,3,3) calibrated bone orientations in the SMPL frame, or None
    quat: object = None  # (T,6,4) raw sensor quaternions wxyz as the file stores them, or None
    calibrated: bool = False
    mapping: list = field(default_factory=list)  # "slot <- source" lines, one per slot
    gt_pose: object = None  # (T,24,3,3) SMPL local rotations, or None
    gt_trans: object = None  # (T,3) metres, or None
    timestamps: object = None  # (T,) seconds since the recording's start, or None (a regular grid)
    notes: list = field(default_factory=list)  # conversions, ignored sensors, damage, gaps, invalid samples
    missing_frames: object = None  # (T,) bool: no record of the file at this frame time (a gap), or None

    def __len__(self):
        return int(self.acc.shape[0])

    def require_calibrated(self):
        """Orientations ready for the engine, or an InputError explaining why there are none."""
        if self.ori is None:
            raise InputError("the recording carries raw sensor orientations without a calibration; "
                             "calibrate it (T-pose) before solving", path=self.path)
        return self.ori


def check_fps(value, path, field="fps", line=None, what="frame rate"):
    """value as a float in [FPS_MIN, FPS_MAX] Hz, or an InputError naming the field."""
    try:
        fps = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{what} {value!r} is not a number", path=path, line=line, field=field) from None
    if not FPS_MIN <= fps <= FPS_MAX:  # also refuses NaN
        raise InputError(f"{what} {fps:g} Hz is outside {FPS_MIN:g}..{FPS_MAX:g} Hz", path=path, line=line,
                         field=field)
    return fps
