"""Small vectorised helpers the retargeter needs beyond gaip_blender.rotations."""
import numpy as np

from gaip_mocap.gaip_blender.rotations import normalize


def rotation_between(u, v):
    """Minimal rotation (...,3,3) taking unit direction u onto v (both (...,3), broadcast).

    Antiparallel inputs get a half turn about an axis perpendicular to u.
    """
    u = normalize(u)
    v = normalize(v)
    u, v = np.broadcast_arrays(u, v)
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(u * v, axis=-1)
    # perpendicular fallback axis for the antiparallel case
    alt = np.cross(u, np.array([1.0, 0.0, 0.0]))
    alt = np.where(np.linalg.norm(alt, axis=-1, keepdims=True) < 1e-6, np.cross(u, [0.0, 1.0, 0.0]), alt)
    anti = (s < 1e-9) & (c < 0)
    axis = np.where(anti[..., None], normalize(alt), axis / np.maximum(s, 1e-12)[..., None])
    s = np.where(anti, 0.0, s)
    k = np.zeros(u.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -axis[..., 2], axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = axis[..., 2], -axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -axis[..., 1], axis[..., 0]
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + s[..., None, None] * k + (1.0 - c)[..., None, None] * (k @ k)


def frame_from(primary, secondary):
    """Right-handed orthonormal frame (...,3,3) whose columns are (p, s', p x s') with s' the part of
    `secondary` perpendicular to `primary`. Column order is the caller's choice of axes."""
    p = normalize(primary)
    s = normalize(secondary - np.sum(secondary * p, axis=-1, keepdims=True) * p)
    return np.stack([p, s, np.cross(p, s)], axis=-1)


def signed_angle(a, b, axis):
    """Angle (radians) from a to b about `axis` after projecting both onto the plane normal to it."""
    axis = normalize(axis)
    a = a - np.sum(a * axis, -1, keepdims=True) * axis
    b = b - np.sum(b * axis, -1, keepdims=True) * axis
    return np.arctan2(np.sum(np.cross(a, b) * axis, -1), np.sum(a * b, -1))


def angle_between(a, b):
    a = normalize(a)
    b = normalize(b)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))
