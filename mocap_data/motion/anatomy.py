"""Anatomy verdict of a retargeted clip: do knees and elbows bend the way SMPL's do?

In SMPL's palms-down T-pose a knee flexes about x and an elbow about y (docs/references.md#smpl-skeleton),
whatever the source rig's own axes. A retarget that got the thigh's or upper arm's absolute twist
wrong (a synthesised rest pose that missed, a wrong rest frame) bends them about another axis even
when every direction and relative twist figure is perfect, so this is the check that catches it.

Flexion is the swing part of the joint's local rotation (its twist about the lower bone removed:
forearm pronation is not flexion, and CMU/HDM05 elbows carry a lot of it). |cos| between the swing
axis and the SMPL hinge axis, over frames that flex more than MIN_FLEX_DEG; a hinge passes with a
median of at least MIN_COS, and one with no such frame is not judged.
"""
from dataclasses import dataclass

import numpy as np

from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_quat, normalize
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS

MIN_FLEX_DEG = 30.0
MIN_COS = 0.8
# SMPL joints (left, right) with the child whose rest offset is the lower bone, hinge axis index and name
HINGES = {"knee": (((4, 7), (5, 8)), 0, "x"), "elbow": (((18, 20), (19, 21)), 1, "y")}
REST_HINT = ('add "rest": {"tpose_frame": N} (a frame that is a T-pose) or {"tpose_file": "bind.bvh"} '
             '(your rig\'s T-pose or bind pose, same joints) to the skeleton map; docs/skeleton-map.md')


def flexion(local_rots, joint, child):
    """Swing axis-angle (T,3) of SMPL joint `joint`: its local rotation without the twist about the
    bone to `child`."""
    r = np.asarray(local_rots)[:, joint]
    bone = normalize(REST_OFFSETS[child])
    q = matrix_to_quat(r)
    twist = 2.0 * np.arctan2(q[:, 1:] @ bone, q[:, 0])
    return matrix_to_axis_angle(r @ axis_angle_to_matrix(np.outer(-twist, bone)))


def hinge_cosines(local_rots, name):
    """|cos| of the flexion axis of hinge `name` with its SMPL axis, frames flexing > MIN_FLEX_DEG."""
    pairs, ax, _ = HINGES[name]
    vals = []
    for joint, child in pairs:
        aa = flexion(local_rots, joint, child)
        n = np.linalg.norm(aa, axis=-1)
        sel = n > np.radians(MIN_FLEX_DEG)
        vals.append(np.abs(aa[sel, ax]) / n[sel])
    return np.concatenate(vals)


@dataclass
class HingeVerdict:
    name: str
    axis: str
    frames: int          # joint-frames judged (both sides together)
    median: float        # nan when frames == 0
    p5: float

    @property
    def judged(self):
        return self.frames > 0

    @property
    def ok(self):
        return not self.judged or self.median >= MIN_COS

    def line(self):
        if not self.judged:
            return f"{self.name} flexion about SMPL {self.axis}: no frames to judge (none flex > {MIN_FLEX_DEG:.0f} deg)"
        return (f"{self.name} flexion about SMPL {self.axis}: median |cos| {self.median:.2f} over {self.frames} "
                f"joint-frames {'ok' if self.ok else f'FAIL (needs >= {MIN_COS})'}")

    def as_dict(self):
        return {"frames": self.frames, "median_cos": None if not self.judged else round(self.median, 3),
                "p5_cos": None if not self.judged else round(self.p5, 3),
                "verdict": "not judged" if not self.judged else "ok" if self.ok else "FAIL"}


def judge_values(name, values):
    v = np.asarray(values, dtype=np.float64)
    med = float(np.median(v)) if v.size else float("nan")
    p5 = float(np.percentile(v, 5)) if v.size else float("nan")
    return HingeVerdict(name, HINGES[name][2], int(v.size), med, p5)


@dataclass
class Anatomy:
    hinges: tuple        # HingeVerdict per hinge

    @property
    def ok(self):
        return all(h.ok for h in self.hinges)

    @property
    def judged(self):
        return any(h.judged for h in self.hinges)

    def reason(self):
        """One line naming what failed, or "" when nothing did."""
        bad = [h for h in self.hinges if not h.ok]
        if not bad:
            return ""
        what = "; ".join(f"{h.name}s bend about SMPL {h.axis} with median |cos| {h.median:.2f} (needs >= {MIN_COS})"
                         for h in bad)
        return f"{what}: a bone's twist is wrong, usually the rest pose"

    def as_dict(self):
        return {"ok": self.ok, **{h.name: h.as_dict() for h in self.hinges}}


def judge(local_rots):
    """Anatomy of one clip's SMPL local rotations (T,24,3,3)."""
    return Anatomy(tuple(judge_values(n, hinge_cosines(local_rots, n)) for n in HINGES))


def warning(anatomy, reference=""):
    """The warning `synth`, `corpus build` and `evaluate` print for a clip that fails, else ""."""
    if anatomy.ok:
        return ""
    hint = f" (rest pose: {reference})" if reference else ""
    return f"anatomy FAIL: {anatomy.reason()}{hint}; {REST_HINT}"


def motion_warning(motion):
    """warning() for an SmplMotion (its `anatomy` and `reference`); "" when it passes or was not judged."""
    anatomy = getattr(motion, "anatomy", None)
    return "" if anatomy is None else warning(anatomy, getattr(motion, "reference", ""))
