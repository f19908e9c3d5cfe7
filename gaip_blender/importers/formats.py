"""The IMU file formats, named once: the importer each extension goes to, and what the file
browsers, the batch folder scan and the messages list."""
from dataclasses import dataclass


@dataclass(frozen=True)
class Format:
    extension: str
    importer: str  # module of gaip_blender.importers
    label: str


FORMATS = (
    Format(".gtake", "take", "GAIP take"),
    Format(".pkl", "dip_pkl", "DIP-IMU"),
    Format(".mvnx", "mvnx", "Xsens MVNX"),
    Format(".csv", "csv_imu", "CSV"),
)
EXTENSIONS = {f.extension: f.importer for f in FORMATS}


def file_glob():
    """'*.gtake;*.pkl;...' for a Blender file browser's filter_glob."""
    return ";".join("*" + f.extension for f in FORMATS)


def listing():
    """'.gtake, .pkl, .mvnx, .csv' for messages."""
    return ", ".join(f.extension for f in FORMATS)
