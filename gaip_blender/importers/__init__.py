"""IMU file importers (docs/importers.md). `load_imu_file(path)` picks one by extension.

Every importer returns an ImuRecording whose six slots are in TransPose order (skeleton.IMU_NAMES),
reports which source sensor it mapped to each slot (`recording.mapping`), and refuses with an
InputError a file that lacks one of the six.
"""
from pathlib import Path

from ..errors import InputError
from .recording import ImuRecording

EXTENSIONS = {".gtake": "take", ".pkl": "dip_pkl", ".mvnx": "mvnx", ".csv": "csv_imu"}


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
    return load(path, sensor_map)


def is_imu_file(path):
    return Path(path).suffix.lower() in EXTENSIONS


__all__ = ["ImuRecording", "load_imu_file", "is_imu_file", "EXTENSIONS"]
