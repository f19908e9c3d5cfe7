"""Skeleton maps: which source joint stands at each SMPL joint, and how the rest pose is given.

Format (docs/skeleton-map.md): {"format": "gaip-skeleton-map", "version": 1, "joints": {smpl: source},
"rest": "zero" | "synthesize" | "auto" | {"tpose_frame": N} | {"tpose_file": PATH, "tpose_frame": N}, "units": "auto"|"m"|"cm"|"mm"|"inch"|<metres per unit>,
"up": "auto"|"+y"|"-y"|"+z"|..., "hand_landmarks": {"left_thumb"|"left_index"|"left_pinky"|...: source}}.
"""
from dataclasses import dataclass, field
from pathlib import Path

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.skeleton import JOINT_NAMES

from .json_file import read_json

MAP_DIR = Path(__file__).with_name("skeleton_maps")
REQUIRED = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
            "neck", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
            "left_wrist", "right_wrist")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "in": 0.0254}
LANDMARKS = tuple(f"{s}_{k}" for s in ("left", "right") for k in ("thumb", "index", "pinky"))


@dataclass
class SkeletonMap:
    name: str
    joints: dict                 # smpl name -> source name
    rest: object = "auto"        # "zero" | "synthesize" | "auto" | {"tpose_frame": N[, "tpose_file": PATH]}
    units: object = "auto"
    up: str = "auto"
    hand_landmarks: dict = field(default_factory=dict)
    path: str = None

    @property
    def rest_file(self):
        """The T-pose file a "tpose_file" rest names (relative to the map's folder), else None."""
        if not isinstance(self.rest, dict) or "tpose_file" not in self.rest:
            return None
        p = Path(self.rest["tpose_file"])
        if not p.is_absolute() and self.path and Path(self.path).suffix:
            p = Path(self.path).parent / p
        return p

    def resolve(self, names, path=None):
        """SMPL index -> source joint index (or None); landmark name -> index. Raises InputError."""
        index = {n: i for i, n in enumerate(names)}
        missing = [s for s in REQUIRED if self.joints.get(s) not in index]
        if missing:
            detail = ", ".join(f"{s} ({self.joints[s]!r} not in the file)" if s in self.joints else s
                               for s in missing)
            raise InputError(f"skeleton map {self.name!r} cannot map SMPL joints: {detail}", path=path)
        smpl = [index.get(self.joints.get(n)) for n in JOINT_NAMES]
        marks = {k: index[v] for k, v in self.hand_landmarks.items() if v in index}
        return smpl, marks


def _as_int(value):
    """int(value), or None for what int() refuses (a JSON null, list, "x": found by fuzzing)."""
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return None


def parse_map(doc, origin="<map>"):
    if not isinstance(doc, dict):
        raise InputError("a skeleton map must be a JSON object", path=origin)
    if doc.get("format", "gaip-skeleton-map") != "gaip-skeleton-map":
        raise InputError(f"unknown map format {doc.get('format')!r}", path=origin, field="format")
    if _as_int(doc.get("version", 1)) != 1:
        raise InputError(f"unsupported map version {doc.get('version')!r}", path=origin, field="version")
    joints = doc.get("joints")
    if not isinstance(joints, dict) or not all(isinstance(v, str) for v in joints.values()):
        raise InputError("'joints' must map SMPL joint names to source joint names", path=origin,
                         field="joints")
    unknown = sorted(set(joints) - set(JOINT_NAMES))
    if unknown:
        raise InputError(f"not SMPL joint names: {', '.join(unknown)} (expected some of "
                         f"{', '.join(JOINT_NAMES)})", path=origin, field="joints")
    rest = doc.get("rest", "auto")
    if isinstance(rest, dict):
        rest = {"tpose_frame": 0, **rest} if "tpose_file" in rest else rest
        frame = rest.get("tpose_frame")
        if (not set(rest) <= {"tpose_frame", "tpose_file"} or "tpose_frame" not in rest
                or not isinstance(frame, int) or isinstance(frame, bool) or frame < 0):
            raise InputError("'rest' object must be {\"tpose_frame\": N} with N >= 0, optionally with "
                             "\"tpose_file\": PATH", path=origin, field="rest")
        if "tpose_file" in rest and not (isinstance(rest["tpose_file"], str) and rest["tpose_file"].strip()):
            raise InputError("'rest.tpose_file' must be a file path", path=origin, field="rest.tpose_file")
    elif rest not in ("zero", "synthesize", "auto"):
        raise InputError(f"'rest' must be \"zero\", \"synthesize\", \"auto\", {{\"tpose_frame\": N}} or "
                         f"{{\"tpose_file\": PATH}}, not {rest!r}", path=origin, field="rest")
    units = doc.get("units", "auto")
    if not (units == "auto" or (isinstance(units, str) and units in UNITS) or (isinstance(units, (int, float)) and units > 0)):
        raise InputError(f"'units' must be auto, m, cm, mm, inch or metres per unit, not {units!r}",
                         path=origin, field="units")
    up = doc.get("up", "auto")
    if up not in ("auto", "+x", "-x", "+y", "-y", "+z", "-z"):
        raise InputError(f"'up' must be auto or one of +x -x +y -y +z -z, not {up!r}", path=origin, field="up")
    marks = doc.get("hand_landmarks", {})
    if not isinstance(marks, dict) or set(marks) - set(LANDMARKS):
        raise InputError(f"'hand_landmarks' keys must be among {', '.join(LANDMARKS)}", path=origin,
                         field="hand_landmarks")
    return SkeletonMap(name=str(doc.get("name", Path(str(origin)).stem)), joints=dict(joints), rest=rest,
                       units=units, up=up, hand_landmarks=dict(marks), path=str(origin))


def load_map(spec):
    """A SkeletonMap from a SkeletonMap, a dict, a built-in name ("cmu-daz") or a JSON file path."""
    if isinstance(spec, SkeletonMap):
        return spec
    if isinstance(spec, dict):
        return parse_map(spec)
    p = Path(spec)
    if not p.suffix and (MAP_DIR / f"{spec}.json").exists():
        p = MAP_DIR / f"{spec}.json"
    return parse_map(read_json(p, "skeleton map"), p)


def builtin_maps():
    return {p.stem: load_map(p) for p in sorted(MAP_DIR.glob("*.json"))}
