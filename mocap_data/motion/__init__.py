"""Mocap readers and retargeting to SMPL (numpy only).

    motion = load_smpl_motion("clip.bvh")          # SmplMotion at 60 fps in SMPL's frame
    for path in iter_motion_files("../shared/data/mocap"): ...

Formats: BVH, ASF/AMC, the cmu-expmap CSV (+ skeleton.json), DeepMimic JSON on the humanoid3d
character (deepmimic.py; low fidelity: 15 joints, 1-DoF knees and elbows, no wrists, hands or toes,
30 fps). The corpus's `cmu-deepmimic` folder is listed only on request (`iter_motion_files(root,
deepmimic=True)` or a root inside that folder): SOURCES.md says to use it last, or not at all.
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .anatomy import judge as judge_anatomy
from .clipinfo import ClipInfo, clip_info
from .detect import detect_map
from .framerate import true_fps
from .maps import SkeletonMap, builtin_maps, load_map
from .reader import read_source
from .resample import resample
from .retarget import retarget

__all__ = ["SmplMotion", "load_smpl_motion", "iter_motion_files", "read_source", "clip_info", "ClipInfo",
           "SkeletonMap", "load_map", "builtin_maps", "detect_map", "retarget"]


@dataclass
class SmplMotion:
    local_rots: np.ndarray  # (T,24,3,3) float64 SMPL local rotations, SMPL frame (+y up, +z forward)
    trans: np.ndarray       # (T,3) metres; pelvis world position = REST_OFFSETS[0] + trans
    fps: float
    name: str
    source: str
    subject: str
    licence: str
    path: str = ""
    source_fps: float = 0.0       # the clip's true frame rate before resampling
    skeleton_map: str = ""        # name of the map used
    reference: str = ""           # how the rest pose was found: "zero", "frame N" or "synthesized"
    extra: dict = field(default_factory=dict)
    anatomy: object = None        # anatomy.Anatomy: do knees and elbows bend about SMPL's axes?

    @property
    def num_frames(self):
        return self.local_rots.shape[0]


def load_smpl_motion(path, skeleton_map=None, fps=60.0):
    """Read, retarget to SMPL and resample to `fps` (slerp / linear). Raises InputError."""
    src = read_source(path)
    src.fps = true_fps(path, src.fps)
    smap = load_map(skeleton_map) if skeleton_map is not None else detect_map(src.names, path, src.parents)
    res = retarget(src, smap)
    local, trans = resample(res.local_rots, res.trans, src.fps, fps)
    info = clip_info(path)
    return SmplMotion(local_rots=local, trans=trans, fps=float(fps), name=info.name, source=info.source,
                      subject=info.subject, licence=info.licence, path=str(path), source_fps=src.fps,
                      skeleton_map=smap.name, reference=res.reference,
                      extra={"axes": res.axes, "units_to_m": res.units_to_m, "stride_scale": res.stride_scale},
                      anatomy=judge_anatomy(local))


_SKIP = ("cmu-daz/standard.bvh",)  # the source's rest skeleton, not a take
DEEPMIMIC_FOLDER = "cmu-deepmimic"     # the corpus's low-fidelity DeepMimic clips


def _is_json_motion(path):
    try:
        with open(path, "rb") as fh:
            return fh.read(64).lstrip().startswith(b"{")
    except OSError:
        return False


def iter_motion_files(root, deepmimic=False):
    """Supported motion files under root (sorted): .bvh, .amc, the expmap .txt files below a
    skeleton.json, and DeepMimic JSON .txt files. DeepMimic clips inside a `cmu-deepmimic` folder below
    root (the corpus's low-fidelity clips) are listed only with deepmimic=True; a root inside that
    folder, or DeepMimic files elsewhere, are always listed."""
    root = Path(root)
    if root.is_file():
        yield root
        return
    expmap_roots = [p.parent for p in root.rglob("skeleton.json")]
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        if any(p.as_posix().endswith(s) for s in _SKIP):
            continue
        ext = p.suffix.lower()
        if ext in (".bvh", ".amc"):
            yield p
        elif ext == ".txt":
            if any(r in p.parents for r in expmap_roots):
                yield p
            elif _is_json_motion(p):
                if deepmimic or DEEPMIMIC_FOLDER not in p.relative_to(root).parts[:-1]:
                    yield p
