"""Pick a skeleton map for a file's joint names: a built-in map, else a naming-scheme guess."""
from gaip_mocap.gaip_blender.errors import InputError
from .maps import REQUIRED, builtin_maps


def detect_map(names, path=None, parents=None):
    best, best_n = None, -1
    for smap in builtin_maps().values():
        have = set(names)
        if all(smap.joints.get(r) in have for r in REQUIRED):
            n = sum(v in have for v in smap.joints.values())
            if n > best_n:
                best, best_n = smap, n
    if best is not None:
        return best
    from .naming import guess_map
    return guess_map(names, parents, path)
