"""Where the reference pose of a clip is, and the axis change from the file's world to SMPL's.

A reference is a pose whose limbs are a T-pose up to a swing without twist: zero channels, a named
frame, or the first frame (`rest` of the skeleton map). Arms lowered sideways (an A-pose) are raised
back to horizontal about the body's forward axis before use, so an A-pose rest gives the same result
as the T-pose it was made from. Without a reference the T-pose is synthesised (synth_tpose) and the
world axes come from the clip.
"""
from dataclasses import dataclass

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, normalize
from .geometry import angle_between
from .reader import read_source

_AXES = np.eye(3)
ARM_LOWERED_DEG = 10.0   # arms lower than this at the reference are raised to horizontal
A_POSE_MAX_DEG = 60.0    # an A-pose lowers the arms at most this much


@dataclass
class Reference:
    axes: np.ndarray      # A (3,3): rows = SMPL left, up, forward in file coordinates
    glob: np.ndarray      # (J,3,3) source globals of the reference pose (file axes), None if synthesised
    pos: np.ndarray       # (J,3) positions (file axes, metres), None if synthesised
    name: str             # "zero", "frame N", "file" or "synthesized"


def snap_axis(v, exclude=None):
    """Nearest signed world axis to v (optionally perpendicular to `exclude`)."""
    best, score = None, -2.0
    for ax in _AXES:
        if exclude is not None and abs(ax @ exclude) > 0.5:
            continue
        for s in (1.0, -1.0):
            c = float(s * ax @ v)
            if c > score:
                best, score = s * ax, c
    return best


def up_vector(up):
    return _AXES["xyz".index(up[1])] * (1.0 if up[0] == "+" else -1.0)


def detect_axes(pos_ref, idx, up="auto"):
    """A (3,3) with rows (left, up, forward) in source world coordinates, from one pose."""
    hips_mid = 0.5 * (pos_ref[idx[1]] + pos_ref[idx[2]])
    u = snap_axis(normalize(pos_ref[idx[12]] - hips_mid)) if up == "auto" else up_vector(up)
    left = snap_axis(normalize(pos_ref[idx[1]] - pos_ref[idx[2]]), exclude=u)
    return np.stack([left, u, np.cross(left, u)])


def clip_axes(pos, rest_pos, idx, up="auto"):
    """Axes for a clip without a reference pose: up is the world axis nearest the clip's median
    hips-to-neck direction; left comes from the zero-channel pose when that pose stands upright with
    a horizontal hip line (a rig whose rest is not a T-pose, like cmu-cc's), else it is +x (+y where x
    is up): BVH worlds put the subject's left on +x whether y or z is up."""
    hips = 0.5 * (pos[:, idx[1]] + pos[:, idx[2]])
    u = (snap_axis(normalize(np.median(normalize(pos[:, idx[12]] - hips), axis=0)))
         if up == "auto" else up_vector(up))
    rest_left = normalize(rest_pos[idx[1]] - rest_pos[idx[2]])
    rest_up = normalize(rest_pos[idx[12]] - 0.5 * (rest_pos[idx[1]] + rest_pos[idx[2]]))
    if abs(rest_left @ u) < np.sin(np.radians(30)) and rest_up @ u > np.cos(np.radians(30)):
        left = snap_axis(rest_left, exclude=u)
    else:
        left = _AXES[1] if abs(u[0]) > 0.5 else _AXES[0]
    return np.stack([left, u, np.cross(left, u)])


def _arm_elevation(pos, idx, shoulder, elbow):
    """Degrees above horizontal of the upper arm (pos in SMPL axes), in the coronal plane."""
    u = pos[idx[elbow]] - pos[idx[shoulder]]
    return float(np.degrees(np.arctan2(u[1], abs(u[0]))))


def looks_like_tpose(pos, idx, tol_deg=25.0):
    """pos (J,3) in SMPL axes. Upper arms and forearms along +-x, legs down, trunk up."""
    tol = np.deg2rad(tol_deg)
    checks = [((16, 18), (1, 0, 0)), ((18, 20), (1, 0, 0)), ((17, 19), (-1, 0, 0)), ((19, 21), (-1, 0, 0)),
              ((1, 4), (0, -1, 0)), ((4, 7), (0, -1, 0)), ((2, 5), (0, -1, 0)), ((5, 8), (0, -1, 0)),
              ((0, 12), (0, 1, 0))]
    for (a, b), d in checks:
        if angle_between(pos[idx[b]] - pos[idx[a]], np.array(d, float)) > tol:
            return False
    return True


def looks_like_rest(pos, idx, parents):
    """A T-pose, or an A-pose (arms lowered sideways by up to A_POSE_MAX_DEG)."""
    return looks_like_tpose(raise_arms(None, pos, idx, parents)[1], idx)


def raise_arms(glob, pos, idx, parents, axes=None):
    """Raise arms hanging more than ARM_LOWERED_DEG (up to A_POSE_MAX_DEG) below horizontal back to
    horizontal, turning each arm's joints about the forward axis through its shoulder.

    pos (J,3) and glob (J,3,3) in file axes when `axes` (A) is given, else in SMPL axes. Returns copies.
    """
    A = np.eye(3) if axes is None else axes
    p = pos @ A.T
    out_p, out_g = pos.copy(), None if glob is None else glob.copy()
    for shoulder, elbow, side in ((16, 18, -1.0), (17, 19, 1.0)):
        elev = _arm_elevation(p, idx, shoulder, elbow)
        if not -A_POSE_MAX_DEG <= elev <= -ARM_LOWERED_DEG:
            continue
        turn = A.T @ axis_angle_to_matrix(np.array([0.0, 0.0, side * np.radians(elev)])) @ A
        arm = _below(parents, idx[shoulder])
        centre = pos[idx[shoulder]]
        out_p[arm] = (pos[arm] - centre) @ turn.T + centre
        if glob is not None:
            out_g[arm] = turn @ glob[arm]
    return out_g, out_p


def _below(parents, j):
    """j and every joint below it."""
    out, stack = [], [j]
    while stack:
        k = stack.pop()
        out.append(k)
        stack += [c for c, p in enumerate(parents) if p == k]
    return np.array(sorted(out))


def read_rest_file(smap, names, units_to_m):
    """(glob (J,3,3), pos (J,3)) of frame `tpose_frame` of the map's `tpose_file`, indexed like `names`."""
    path = smap.rest_file
    if not path.is_file():
        raise InputError("the T-pose file the skeleton map names does not exist", path=path, field="rest.tpose_file")
    src = read_source(path).scaled(units_to_m)
    n = smap.rest.get("tpose_frame", 0)
    if n >= src.num_frames:
        raise InputError(f"the map says frame {n} is a T-pose but this file has {src.num_frames} frames",
                         path=path, field="rest.tpose_frame")
    where = {name: i for i, name in enumerate(src.names)}
    missing = [name for name in names if name not in where]
    if missing:
        raise InputError(f"the T-pose file lacks joints of the clip: {', '.join(missing[:8])}"
                         f"{' ...' if len(missing) > 8 else ''}", path=path, field="rest.tpose_file")
    glob, pos = src.fk()
    order = [where[name] for name in names]
    return glob[n, order], pos[n, order]


def choose_reference(glob, pos, rest_g, rest_p, idx, parents, smap, path=None, rest_file=None):
    """The Reference for a clip (glob (T,J,3,3), pos (T,J,3) in metres; rest_* the zero-channel pose).

    rest_file: (glob, pos) of the map's "tpose_file" pose (read_rest_file).
    """
    rest, up = smap.rest, smap.up
    T = glob.shape[0]
    if isinstance(rest, dict) and "tpose_file" in rest:
        g, p = rest_file
        return Reference(detect_axes(p, idx, up), g, p, "file")
    if isinstance(rest, dict):
        n = rest["tpose_frame"]
        if n >= T:
            raise InputError(f"the map says frame {n} is a T-pose but the clip has {T} frames",
                             path=path, field="rest")
        return Reference(detect_axes(pos[n], idx, up), glob[n], pos[n], f"frame {n}")
    if rest == "zero":
        return Reference(detect_axes(rest_p, idx, up), rest_g, rest_p, "zero")
    if rest == "auto":
        A = detect_axes(rest_p, idx, up)
        if looks_like_rest(rest_p @ A.T, idx, parents):
            return Reference(A, rest_g, rest_p, "zero")
        A = detect_axes(pos[0], idx, up)
        if looks_like_rest(pos[0] @ A.T, idx, parents):
            return Reference(A, glob[0], pos[0], "frame 0")
    return Reference(clip_axes(pos, rest_p, idx, up), None, None, "synthesized")
