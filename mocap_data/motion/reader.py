"""Read any supported mocap file into a SourceMotion, by extension."""
from pathlib import Path

from gaip_mocap.gaip_blender.errors import InputError
from .asfamc import find_asf, read_amc, read_asf
from .bvh import read_bvh
from .expmap import read_expmap


def read_source(path):
    """Read any supported mocap file into a SourceMotion (file units, header frame rate)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", path=path)
    ext = path.suffix.lower()
    if ext == ".bvh":
        return read_bvh(path)
    if ext == ".amc":
        return read_amc(path, read_asf(find_asf(path)))
    if ext in (".txt", ".csv", ".json"):
        with open(path, "rb") as fh:
            head = fh.read(64).lstrip()
        if head.startswith(b"{"):
            from .deepmimic import read_deepmimic
            return read_deepmimic(path)
        return read_expmap(path)
    raise InputError(f"unsupported file type {ext!r} (expected .bvh, .amc, expmap .txt or DeepMimic .txt)",
                     path=path)
