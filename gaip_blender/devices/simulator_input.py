"""What the simulator streams: a take, any IMU file, or an .npz clip of ori/acc arrays, as model-frame
arrays (the live panel's Start simulator button and `python -m gaip_blender simulate` read it the same way)."""
from pathlib import Path

import numpy as np

from ..errors import InputError


def load_motion(path):
    """(ori (T,6,3,3) model frame, acc (T,6,3), valid (T,6), fps) from a take, IMU file or clip."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", path=path)
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                ori, acc = np.asarray(z["ori"], np.float64), np.asarray(z["acc"], np.float64)
                fps = float(z["fps"]) if "fps" in z.files else 60.0
        except KeyError as exc:
            raise InputError("clip lacks an array", path=path, field=str(exc).strip("'\"")) from None
        except (OSError, ValueError) as exc:
            raise InputError(f"not a readable .npz clip: {exc}", path=path) from None
        valid = np.ones(ori.shape[:2], bool)
    else:
        from ..importers import load_imu_file
        rec = load_imu_file(path)
        ori, acc, valid, fps = rec.require_calibrated(), rec.acc, rec.valid, rec.fps
    if ori.ndim != 4 or ori.shape[1:] != (6, 3, 3) or acc.shape != ori.shape[:2] + (3,):
        raise InputError(f"expected ori (T,6,3,3) and acc (T,6,3), got {ori.shape} and {acc.shape}", path=path)
    if len(ori) < 2:
        raise InputError("needs at least two frames", path=path)
    bad = ~(np.all(np.isfinite(ori), axis=(-1, -2)) & np.all(np.isfinite(acc), axis=-1))
    if bad.any():
        valid = valid & ~bad
        ori, acc = np.where(bad[..., None, None], np.eye(3), ori), np.where(bad[..., None], 0.0, acc)
    return ori, acc, valid, fps
