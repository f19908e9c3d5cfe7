"""Which source sensor feeds each of the six slots (TransPose order, skeleton.IMU_NAMES).

Labels are matched after lower-casing and dropping everything but letters and digits, so
"LeftForeArm", "left_forearm" and "L-ForeArm" all match. A user map {slot: source label} wins.
"""
import re

from ..errors import InputError
from ..skeleton import IMU_NAMES

ALIASES = {
    "left_forearm": ("leftforearm", "lforearm", "llowarm", "leftlowarm", "leftlowerarm", "lowerarml",
                     "forearml", "lefthandimu", "lwrist", "leftwrist"),
    "right_forearm": ("rightforearm", "rforearm", "rlowarm", "rightlowarm", "rightlowerarm", "lowerarmr",
                      "forearmr", "righthandimu", "rwrist", "rightwrist"),
    "left_lower_leg": ("leftlowerleg", "llowleg", "leftlowleg", "lowerlegl", "lshin", "leftshin",
                       "leftshank", "lshank", "leftleg", "lknee", "leftknee"),
    "right_lower_leg": ("rightlowerleg", "rlowleg", "rightlowleg", "lowerlegr", "rshin", "rightshin",
                        "rightshank", "rshank", "rightleg", "rknee", "rightknee"),
    "head": ("head",),
    "pelvis": ("pelvis", "hips", "hip", "root", "sacrum", "waist"),
}


def canon(label):
    return re.sub(r"[^a-z0-9]", "", str(label).lower())


def map_sensors(labels, path, user_map=None, source="sensor"):
    """Indices (6,) into labels for the six slots, and the report lines. InputError if one is missing."""
    canon_labels = [canon(x) for x in labels]
    user_map = dict(user_map or {})
    unknown = set(user_map) - set(IMU_NAMES)
    if unknown:
        raise InputError(f"sensor map names unknown slots {sorted(unknown)}; slots are {list(IMU_NAMES)}",
                         path=path)
    indices, lines, missing = [], [], []
    for slot in IMU_NAMES:
        wanted = [canon(user_map[slot])] if slot in user_map else [canon(slot), *ALIASES[slot]]
        hit = next((i for w in wanted for i, c in enumerate(canon_labels) if c == w), None)
        if hit is None:
            missing.append(slot)
            continue
        indices.append(hit)
        lines.append(f"{slot} <- {labels[hit]} ({source} {hit})")
    if missing:
        raise InputError(f"no sensor for slot(s) {', '.join(missing)}; the file has {list(labels)}. "
                         f"Every take needs all six: {', '.join(IMU_NAMES)} (or pass a sensor map)",
                         path=path, field=missing[0])
    if len(set(indices)) != 6:
        raise InputError(f"one source sensor is mapped to two slots: {lines}", path=path)
    return indices, lines
