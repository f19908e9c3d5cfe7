"""DeepMimic JSON clips: not supported yet."""
from gaip_mocap.gaip_blender.errors import InputError


def read_deepmimic(path):
    raise InputError("DeepMimic JSON clips are not supported yet", path=path)
