"""ImuRecording: what every importer returns (contract in docs/dev-interfaces.md)."""
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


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
    timestamps: object = None  # (T,) seconds, or None
    notes: list = field(default_factory=list)  # conversions applied, sensors ignored, ...

    def __len__(self):
        return int(self.acc.shape[0])

    def require_calibrated(self):
        """Orientations ready for the engine, or an InputError explaining why there are none."""
        if self.ori is None:
            raise InputError("the recording carries raw sensor orientations without a calibration; "
                             "calibrate it (T-pose) before solving", path=self.path)
        return self.ori

    def mapping_report(self):
        return "\n".join(self.mapping)


def check_shapes(rec):
    t = rec.acc.shape[0]
    assert rec.acc.shape == (t, 6, 3) and rec.valid.shape == (t, 6)
    assert rec.ori is None or rec.ori.shape == (t, 6, 3, 3)
    assert rec.quat is None or rec.quat.shape == (t, 6, 4)
    return rec
