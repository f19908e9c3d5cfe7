"""Synthesised T-pose for rigs whose zero-channel rest is not a T-pose and whose clips hold none
(cmu-cc: every bone along +y at rest, docs/references.md#mocap-rest-poses).

For each SMPL bone we need the constant M (source joint frame -> SMPL bone frame) with
G_smpl(t) = A G_src(t) M. M = F_src F_smpl^T, where each F is an anatomical frame (bone axis, anterior
direction): in SMPL the rest bone direction and +z (the T-pose faces +z, palms down so the thumb side
points forward, knees and elbows flex about axes perpendicular to +z); in the source the bone axis in
the joint's own frame (averaged over the clip) and the body's forward direction expressed in the
joint's frame, averaged over the clip (knees, feet, thumbs and the trunk face forward on average).
Rigs almost always align anatomical directions with a local axis, so each estimate is snapped to the
nearest local axis when it lies within 30 degrees of one (cmu-cc: +y along the bone, +z forward).
The pelvis uses its hip line instead of the bone axis; the head uses the clip's mean up direction;
the feet use the vertical as second axis (they point forward); wrists copy the forearm.
"""
import numpy as np

from gaip_mocap.gaip_blender.rotations import normalize
from .geometry import angle_between, frame_from

SNAP_DEG = 30.0


def _snap(v, exclude=None):
    """Nearest signed unit axis to v if within SNAP_DEG (optionally perpendicular to exclude)."""
    v = normalize(v)
    best, c = None, -2.0
    for ax in np.eye(3):
        if exclude is not None and abs(ax @ exclude) > 0.5:
            continue
        for s in (1.0, -1.0):
            if s * ax @ v > c:
                best, c = s * ax, float(s * ax @ v)
    return best if np.degrees(np.arccos(np.clip(c, -1, 1))) < SNAP_DEG else v


def _mean_local(g, v):
    """Mean over frames of world vectors v (T,3) expressed in frames g (T,3,3), normalised."""
    loc = np.einsum("tji,tj->ti", g, normalize(v))
    return normalize(loc.mean(axis=0))


def synthesize_constants(gw, pw, idx, targets, drivers, smpl_rest, main_child):
    """{smpl joint: M (3,3)} for every driven joint. gw (T,J,3,3) = A G, pw (T,J,3) in SMPL axes."""
    T = gw.shape[0]
    up = np.array([0.0, 1.0, 0.0])
    lat = pw[:, idx[1]] - pw[:, idx[2]]
    fwd = normalize(np.cross(lat, up))       # body forward (horizontal), per frame
    z = np.array([0.0, 0.0, 1.0])
    m = {}
    for j, k in drivers.items():
        g = gw[:, k]
        if j in (20, 21):
            continue  # wrists copy the forearm (below)
        if j in (7, 8) and j in targets:
            # the foot points forward, so its second axis is the vertical instead
            a, b = targets[j]
            prim = _snap(_mean_local(g, pw[:, b] - pw[:, a]))
            sec = _snap(_mean_local(g, np.broadcast_to(up, (T, 3))), exclude=prim)
            f_src = frame_from(prim, sec)
            f_smpl = frame_from(smpl_rest[main_child[j]] - smpl_rest[j], up)
        elif j == 0:
            prim = _snap(_mean_local(g, lat))
            sec = _snap(_mean_local(g, np.broadcast_to(up, (T, 3))), exclude=prim)
            f_src = frame_from(prim, sec)
            f_smpl = frame_from(smpl_rest[1] - smpl_rest[2], up)
        elif j == 15 or j not in targets:
            prim = _snap(_mean_local(g, np.broadcast_to(up, (T, 3))))
            sec = _snap(_mean_local(g, fwd), exclude=prim)
            f_src = frame_from(prim, sec)
            f_smpl = frame_from(up, z)
        else:
            a, b = targets[j]
            prim = _snap(_mean_local(g, pw[:, b] - pw[:, a]))
            sec = _snap(_mean_local(g, fwd), exclude=prim)
            f_src = frame_from(prim, sec)
            d = smpl_rest[main_child[j]] - smpl_rest[j]
            if j in (3, 6, 9):
                d = up  # the synthetic T-pose keeps the spine upright; the trunk swing follows the source
            f_smpl = frame_from(d, z)
        m[j] = f_src @ f_smpl.T
    for w, e in ((20, 18), (21, 19)):
        if w in drivers and e in m and drivers[w] == drivers[e]:
            m[w] = m[e]
        elif w in drivers:
            m[w] = m.get(e, np.eye(3))
    return m
