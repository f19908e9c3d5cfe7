"""IMU file importers (docs/importers.md). `load_imu_file(path)` picks one by extension.

Every importer returns an ImuRecording whose six slots are in TransPose order (skeleton.IMU_NAMES),
reports which source sensor it mapped to each slot (`recording.mapping`), and refuses with an
InputError a file that lacks one of the six. `conform` then checks the frame rate, marks invalid
samples missing and places the records on the frame grid of their timestamps, noting what it did.
A reader fails only with an InputError naming the file.
"""
from pathlib import Path

from ..errors import GaipError, InputError
from .conform import conform as _conform  # keeps the name `conform` for the module
from .formats import EXTENSIONS
from .recording import ImuRecording

TIME_FIELD = {"take": "t", "mvnx": "time", "csv_imu": "time"}  # names the timestamps in errors
# what numpy, json, xml and pickle raise on a file they cannot make sense of
READER_FAILURES = (ArithmeticError, LookupError, TypeError, ValueError, RecursionError, MemoryError,
                   OSError, EOFError)


def load_imu_file(path, sensor_map=None):
    path = Path(path)
    kind = EXTENSIONS.get(path.suffix.lower())
    if kind is None:
        raise InputError(f"unsupported IMU file type {path.suffix!r}; supported: "
                         f"{', '.join(sorted(EXTENSIONS))}", path=path)
    if not path.is_file():
        raise InputError("file not found", path=path)
    if kind == "take":
        from .take import load_take as load
    elif kind == "dip_pkl":
        from .dip_pkl import load_dip_pkl as load
    elif kind == "mvnx":
        from .mvnx import load_mvnx as load
    else:
        from .csv_imu import load_csv as load
    try:
        return _conform(load(path, sensor_map), TIME_FIELD.get(kind, "time"))
    except GaipError:
        raise
    except READER_FAILURES as exc:
        raise InputError(f"cannot read the file ({type(exc).__name__}: {str(exc)[:200]})", path=path) from None


def is_imu_file(path):
    return Path(path).suffix.lower() in EXTENSIONS


__all__ = ["ImuRecording", "load_imu_file", "is_imu_file", "EXTENSIONS"]
