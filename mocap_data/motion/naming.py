"""Guess a skeleton map from common naming schemes: Mixamo (mixamorig:LeftForeArm), the CMU BVH
releases (LeftUpLeg, LowerBack, Spine1), Daz (lShldr), CC (CC_Base_L_Forearm) and generic
UpperArm_L / upperarm.L / L_UpperArm names. The spine joints are the chain from the pelvis to the neck.
"""
import re

from gaip_mocap.gaip_blender.errors import InputError
from .maps import REQUIRED, SkeletonMap

_SIDED = {
    "hip": {"upleg", "thigh", "upperleg", "femur"},
    "knee": {"leg", "shin", "calf", "lowerleg", "knee", "tibia"},
    "ankle": {"foot", "ankle"},
    "foot": {"toebase", "toe", "toes", "ball"},
    "collar": {"shoulder", "clavicle", "collar", "collarbone"},
    "shoulder": {"arm", "upperarm", "shldr", "humerus"},
    "elbow": {"forearm", "lowerarm", "elbow", "radius"},
    "wrist": {"hand", "wrist"},
}
_CENTRE = {"pelvis": {"hips", "hip", "pelvis"}, "neck": {"neck", "neck1", "neck01", "lowerneck"},
           "head": {"head"}}
_SKIP = ("twist", "roll", "share", "end", "nub", "site", "thumb", "index", "middle", "mid", "ring",
         "pinky", "finger", "eye", "jaw")
_PREFIX = re.compile(r"^(.*:|cc_base_|bip0?1[ _]|def[-_]|org[-_]|mch[-_])", re.I)
_SIDE = [
    (re.compile(r"^(left)(?=[^a-z]|$)", re.I), None), (re.compile(r"^(right)(?=[^a-z]|$)", re.I), None),
    (re.compile(r"^(Left|Right)"), None),
    (re.compile(r"^([LlRr])[_.\s]"), None), (re.compile(r"^([lr])(?=[A-Z])"), None),
    (re.compile(r"[_.\s]([LlRr])$"), None), (re.compile(r"(Left|Right)$"), None),
]


def split_side(name):
    """('left'|'right'|None, normalised rest of the name)."""
    base = _PREFIX.sub("", name)
    for rx, _ in _SIDE:
        m = rx.search(base)
        if m:
            side = "left" if m.group(1)[0].lower() == "l" else "right"
            rest = base[:m.start(1)] + base[m.end(1):]
            return side, re.sub(r"[^a-z0-9]", "", rest.lower())
    return None, re.sub(r"[^a-z0-9]", "", base.lower())


def guess_map(names, parents=None, path=None):
    depth = []
    for j in range(len(names)):
        d, p = 0, (parents[j] if parents is not None else -1)
        while p is not None and p >= 0:
            d, p = d + 1, parents[p]
        depth.append(d)
    found = {}
    for j, n in enumerate(names):
        low = n.lower()
        if any(s in low for s in _SKIP):
            continue
        side, rest = split_side(n)
        if side:
            for part, words in _SIDED.items():
                if rest in words:
                    key = f"{side}_{part}"
                    if key not in found or depth[j] < depth[found[key]]:
                        found[key] = j
        else:
            for part, words in _CENTRE.items():
                if rest in words and (part not in found or depth[j] < depth[found[part]]):
                    found[part] = j
    joints = {k: names[j] for k, j in found.items()}
    if parents is not None and "pelvis" in found and "neck" in found:
        chain, p = [], parents[found["neck"]]
        while p is not None and p >= 0 and p != found["pelvis"]:
            chain.append(p)
            p = parents[p]
        if p == found["pelvis"]:
            chain = chain[::-1]
            if chain:
                joints["spine1"] = names[chain[0]]
                joints["spine3"] = names[chain[-1]]
            if len(chain) >= 3:
                joints["spine2"] = names[chain[len(chain) // 2]]
    missing = [r for r in REQUIRED if r not in joints]
    if missing:
        raise InputError("could not map these SMPL joints from the file's joint names: " + ", ".join(missing)
                         + " (no built-in map or naming scheme fits; write a skeleton map, see "
                         "docs/skeleton-map.md)", path=path)
    return SkeletonMap(name="auto-named", joints=joints, rest="auto")
