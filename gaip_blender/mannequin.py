"""A light procedural body for an SMPL armature: one capsule per bone (numpy only).

Each capsule runs from a bone's joint to its (main) child joint, or along the bone for leaves, and
every one of its vertices lies exactly `radius` from that segment, so a skinned, posed mannequin can
be checked geometrically. Rigid skinning: each vertex belongs to one bone with weight 1.
"""
import numpy as np

from .skeleton import PARENTS, children

# Capsule radius (m) per SMPL joint's segment, neutral body; 0 = no capsule of its own.
RADIUS = {
    0: 0.10, 1: 0.075, 2: 0.075, 3: 0.10, 4: 0.055, 5: 0.055, 6: 0.10, 7: 0.045, 8: 0.045,
    9: 0.11, 10: 0.035, 11: 0.035, 12: 0.05, 13: 0.045, 14: 0.045, 15: 0.095, 16: 0.05, 17: 0.05,
    18: 0.04, 19: 0.04, 20: 0.035, 21: 0.035, 22: 0.03, 23: 0.03,
}
MAIN_CHILD = {9: 12}
HEAD_LENGTH = 0.12  # the head capsule reaches this far up from the head joint


def capsule(p0, p1, radius, sides=10, rings=3):
    """Vertices (N,3) and faces (list of tuples) of a closed capsule around segment p0-p1.

    sides: vertices around; rings: latitude rings per hemisphere (the equator included).
    """
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    w = p1 - p0
    length = np.linalg.norm(w)
    w = w / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    theta = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    around = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v  # (sides,3)
    verts = [p0 - radius * w]  # bottom pole
    lat = np.linspace(-np.pi / 2, 0, rings + 1)[1:]  # bottom hemisphere rings up to the equator
    ring_list = [(p0, phi) for phi in lat] + [(p1, phi) for phi in -lat[::-1]]
    for centre, phi in ring_list:
        verts.extend(centre + radius * (np.cos(phi) * around + np.sin(phi) * w))
    verts.append(p1 + radius * w)  # top pole
    verts = np.array(verts)
    faces = []
    n_rings = len(ring_list)
    ring = lambda k, i: 1 + k * sides + (i % sides)  # noqa: E731
    for i in range(sides):
        faces.append((0, ring(0, i + 1), ring(0, i)))
        for k in range(n_rings - 1):
            faces.append((ring(k, i), ring(k, i + 1), ring(k + 1, i + 1), ring(k + 1, i)))
        top = len(verts) - 1
        faces.append((ring(n_rings - 1, i), ring(n_rings - 1, i + 1), top))
    return verts, faces


def segments(heads, tails):
    """(joint, p0, p1, radius) for every capsule, from bone heads/tails (24,3) in SMPL order."""
    kids = children()
    out = []
    for j in range(len(PARENTS)):
        r = RADIUS.get(j, 0.0)
        if r <= 0:
            continue
        if j == 0:  # pelvis: across the hips
            p0, p1 = heads[2], heads[1]
        elif j == 15:  # head: upwards along the bone
            d = tails[j] - heads[j]
            p0, p1 = heads[j], heads[j] + HEAD_LENGTH * d / np.linalg.norm(d)
        elif kids[j]:
            p0, p1 = heads[j], heads[MAIN_CHILD.get(j, kids[j][0])]
        else:
            p0, p1 = heads[j], tails[j]
        out.append((j, np.asarray(p0), np.asarray(p1), r))
    return out


def build(heads, tails, scale=1.0, sides=10, rings=3):
    """The whole mannequin: (verts (N,3), faces, owner (N,) joint index per vertex, parts list)."""
    verts, faces, owner, parts = [], [], [], []
    for j, p0, p1, r in segments(np.asarray(heads), np.asarray(tails)):
        v, f = capsule(p0, p1, r * scale, sides, rings)
        base = sum(len(x) for x in verts)
        verts.append(v)
        faces.extend(tuple(i + base for i in face) for face in f)
        owner.append(np.full(len(v), j))
        parts.append((j, p0, p1, r * scale))
    return np.concatenate(verts), faces, np.concatenate(owner), parts
