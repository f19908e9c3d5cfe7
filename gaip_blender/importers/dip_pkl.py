"""DIP-IMU `.pkl` (and DIP's processed TotalCapture) -> ImuRecording, via a restricted unpickler.

A pickle can run arbitrary code when loaded, so this reader admits only what numpy arrays and plain
containers need (dict, list, tuple, str, numbers are native pickle opcodes; numpy arrays need
numpy's `_reconstruct`, `ndarray`, `dtype` and `_codecs.encode`). Anything else - a function, a class,
`os.system`, `builtins.open` - stops loading with an InputError before it is called.

DIP-IMU: keys `imu_ori` (T,17,3,3), `imu_acc` (T,17,3) m/s^2, `gt` (T,72) SMPL axis-angle, 60 Hz, already
in the SMPL frame (calibrated by DIP); six sensors = DIP sensors [7,8,11,12,0,2]. DIP's TotalCapture:
keys `ori` (T,6,3,3), `acc` (T,6,3), `gt`, sensors L_LowLeg, R_LowLeg, L_LowArm, R_LowArm, Head, Pelvis.
NaNs (DIP has them) become invalid samples that the engine holds (gaip_blender.sample_fill).
"""
import io
import pickle
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rotations import axis_angle_to_matrix
from ..skeleton import IMU_NAMES
from .recording import ImuRecording

DIP_SENSORS = ("head", "sternum", "pelvis", "l_shoulder", "r_shoulder", "l_upper_arm", "r_upper_arm",
               "l_lower_arm", "r_lower_arm", "l_upper_leg", "r_upper_leg", "l_lower_leg", "r_lower_leg",
               "l_hand", "r_hand", "l_foot", "r_foot")
DIP_SIX = (7, 8, 11, 12, 0, 2)
TOTALCAPTURE_SENSORS = ("L_LowLeg", "R_LowLeg", "L_LowArm", "R_LowArm", "Head", "Pelvis")
TOTALCAPTURE_SIX = (2, 3, 0, 1, 4, 5)

_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"), ("numpy", "dtype"), ("_codecs", "encode"),
}


class _ArrayToken:
    """Stands for numpy.ndarray inside a pickle: it may only be handed to _reconstruct, never called."""

    def __init__(self, path):
        self.path = path

    def __call__(self, *args, **kwargs):
        raise InputError("refused to load: the pickle calls numpy.ndarray directly (an allocation "
                         "without data)", path=self.path)


class RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, path):
        super().__init__(file, encoding="latin1")
        self.path = path
        self._ndarray = _ArrayToken(path)

    def find_class(self, module, name):
        if (module, name) in _ALLOWED:
            found = super().find_class(module, name)
            if name == "ndarray":
                return self._ndarray
            if name == "_reconstruct":
                return lambda cls, shape, dtype: self._reconstruct(found, cls, shape, dtype)
            return found
        raise InputError(f"refused to load: the pickle asks for {module}.{name}, which is not a numpy "
                         "array or a plain container (pickles can run code; this one was not run)",
                         path=self.path)

    def _reconstruct(self, real, cls, shape, dtype):
        """numpy pickles an array as _reconstruct(ndarray, (0,), b'b') + a state whose data bytes are
        checked against its shape. Anything else could allocate without data (found by fuzzing: a 1 KB
        pickle calling ndarray((10**6, 17, 3, 3)) made the importer take 1.2 GB)."""
        if cls is not self._ndarray or tuple(shape) != (0,):
            raise InputError("refused to load: the pickle builds an array in a way numpy never writes",
                             path=self.path)
        return real(np.ndarray, (0,), dtype)

    def persistent_load(self, pid):
        raise InputError("refused to load: the pickle uses persistent ids", path=self.path)


def _check_opcodes(data, path):
    """Walk the opcodes without running them (pickletools parses, never calls anything) and refuse
    memo indices no pickler writes: the C unpickler grows its memo table to the largest index, so a
    300-byte file asking for index 10^9 would make it allocate gigabytes (found by fuzzing)."""
    import pickletools

    for count, (op, arg, _pos) in enumerate(pickletools.genops(data)):
        if op.name in ("PUT", "BINPUT", "LONG_BINPUT", "GET", "BINGET", "LONG_BINGET") and int(arg) > count:
            raise InputError(f"refused to load: the pickle uses memo index {int(arg)} after only {count} "
                             "opcodes (not written by a pickler)", path=path)


def safe_load(path):
    try:
        with open(path, "rb") as f:
            data = f.read()  # whole file first: declared lengths can then never exceed what exists
        _check_opcodes(io.BytesIO(data), path)
        obj = RestrictedUnpickler(io.BytesIO(data), path).load()
    except InputError:
        raise
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    except Exception as exc:  # truncated or garbage pickles raise many types
        raise InputError(f"not a readable pickle ({type(exc).__name__}: {exc})", path=path) from None
    return obj


def _array(data, key, path, tail):
    """data[key] as float64 (T, N, *tail); accepts flattened trailing axes, e.g. gt (T,72)."""
    arr = data.get(key)
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu" or arr.ndim < 2:
        raise InputError(f"expected a numeric (T, ...) array under {key!r}", path=path, field=key)
    if arr.shape[0] == 0:
        raise InputError(f"{key!r} has no frames", path=path, field=key)
    per = int(np.prod(tail))
    if arr[0].size % per:
        raise InputError(f"{key!r} has shape {arr.shape}, not (T, N, {', '.join(map(str, tail))})",
                         path=path, field=key)
    return arr.reshape((arr.shape[0], -1) + tail).astype(np.float64)


def load_dip_pkl(path, sensor_map=None):
    data = safe_load(path)
    if not isinstance(data, dict):
        raise InputError(f"expected a dict of arrays, found {type(data).__name__}", path=path)
    if "imu_ori" in data or "imu_acc" in data:
        names, six, okey, akey, fmt = DIP_SENSORS, DIP_SIX, "imu_ori", "imu_acc", "DIP-IMU"
    elif "ori" in data and "acc" in data:
        names, six, okey, akey, fmt = TOTALCAPTURE_SENSORS, TOTALCAPTURE_SIX, "ori", "acc", "TotalCapture (DIP)"
    else:
        raise InputError(f"no IMU arrays: expected keys imu_ori/imu_acc (DIP-IMU) or ori/acc "
                         f"(TotalCapture), found {sorted(map(str, data))}", path=path)
    ori = _array(data, okey, path, (3, 3)) if okey in data else None
    acc = _array(data, akey, path, (3,)) if akey in data else None
    if ori is None or acc is None:
        raise InputError(f"{fmt} file lacks {okey if ori is None else akey}", path=path)
    if sensor_map:
        raise InputError("DIP files have a fixed sensor layout; a sensor map does not apply", path=path)
    if ori.ndim != 4 or acc.ndim != 3 or ori.shape[0] != acc.shape[0] or ori.shape[1] != acc.shape[1]:
        raise InputError(f"{okey} {ori.shape} and {akey} {acc.shape} do not agree", path=path)
    n_sensors = ori.shape[1]
    missing = [IMU_NAMES[k] for k, i in enumerate(six) if i >= n_sensors]
    if missing:
        raise InputError(f"{fmt} file has {n_sensors} sensors, so slot(s) {', '.join(missing)} have none "
                         f"(expected {len(names)})", path=path, field=missing[0])
    six = list(six)
    ori, acc = ori[:, six], acc[:, six]
    valid = np.ones(acc.shape[:2], bool)  # NaN (DIP has them) and non-rotations are marked by conform
    gt_pose = None
    if "gt" in data:
        gt = _array(data, "gt", path, (3,))
        if gt.shape[1:] != (24, 3) or gt.shape[0] != ori.shape[0]:
            raise InputError(f"gt has shape {gt.shape}, expected ({ori.shape[0]}, 72)", path=path, field="gt")
        gt_pose = axis_angle_to_matrix(np.nan_to_num(gt))
    lines = [f"{slot} <- {names[i]} ({fmt} sensor {i})" for slot, i in zip(IMU_NAMES, six)]
    return ImuRecording(path=str(path), name=Path(path).stem, fps=60.0, acc=acc, valid=valid, ori=ori,
                        quat=None, calibrated=True, mapping=lines, gt_pose=gt_pose)
