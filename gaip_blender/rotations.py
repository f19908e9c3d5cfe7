"""Rotation conversions, vectorised over leading axes. Numpy only.

Conventions: rotation matrices act on column vectors (v' = R v); quaternions are (w, x, y, z) like
Blender's; axis-angle is a 3-vector whose norm is the angle in radians; 6D is the first two columns
of the matrix, concatenated (TransPose's r6d: [R[:,0], R[:,1]]).
"""
import numpy as np

_EPS = 1e-12


def normalize(v, axis=-1):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.maximum(n, _EPS)


def quat_to_matrix(q):
    q = normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m):
    """Shepperd's method; robust at 180°. Returns w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty((m.shape[0], 4))
    # case w largest
    s = np.sqrt(np.maximum(1.0 + tr, _EPS)) * 2
    qw = np.stack([0.25 * s, (m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s,
                   (m[:, 1, 0] - m[:, 0, 1]) / s], -1)
    s = np.sqrt(np.maximum(1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], _EPS)) * 2
    qx = np.stack([(m[:, 2, 1] - m[:, 1, 2]) / s, 0.25 * s, (m[:, 0, 1] + m[:, 1, 0]) / s,
                   (m[:, 0, 2] + m[:, 2, 0]) / s], -1)
    s = np.sqrt(np.maximum(1.0 + m[:, 1, 1] - m[:, 0, 0] - m[:, 2, 2], _EPS)) * 2
    qy = np.stack([(m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 0, 1] + m[:, 1, 0]) / s, 0.25 * s,
                   (m[:, 1, 2] + m[:, 2, 1]) / s], -1)
    s = np.sqrt(np.maximum(1.0 + m[:, 2, 2] - m[:, 0, 0] - m[:, 1, 1], _EPS)) * 2
    qz = np.stack([(m[:, 1, 0] - m[:, 0, 1]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s,
                   (m[:, 1, 2] + m[:, 2, 1]) / s, 0.25 * s], -1)
    q = np.choose(k[:, None], [qw, qx, qy, qz])
    q = normalize(q)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(shape + (4,))


def axis_angle_to_quat(aa):
    aa = np.asarray(aa, dtype=np.float64)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle with a Taylor fallback near zero
    small = angle < 1e-8
    k = np.where(small, 0.5 - angle ** 2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), aa * k], axis=-1)


def quat_to_axis_angle(q):
    q = normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    k = np.where(small, 2.0 / np.maximum(w, _EPS), angle / np.where(small, 1.0, s))
    return v * k


def axis_angle_to_matrix(aa):
    """Rodrigues' formula, I + sin(t)/t K + (1 - cos t)/t^2 K^2, written out element by element (the same
    matrix as through the quaternion, with fewer array passes)."""
    aa = np.asarray(aa, dtype=np.float64)
    out = np.empty(aa.shape[:-1] + (3, 3))
    for i, row in enumerate(rodrigues_entries(aa[..., 0], aa[..., 1], aa[..., 2])):
        for j, value in enumerate(row):
            out[..., i, j] = value
    return out


def rodrigues_entries(x, y, z):
    """The nine entries (rows of three) of the rotation of axis-angle components x, y, z (arrays of one
    shape): axis_angle_to_matrix's arithmetic, for callers that keep matrices in another layout."""
    t = np.sqrt(x * x + y * y + z * z)
    small = t < 1e-6
    safe = np.where(small, 1.0, t)
    a = np.where(small, 1.0, np.sin(t) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(t)) / (safe * safe))
    bx, by, bz, ax, ay, az = b * x, b * y, b * z, a * x, a * y, a * z
    bxy, bxz, byz = bx * y, bx * z, by * z
    return ((1.0 - by * y - bz * z, bxy - az, bxz + ay),
            (bxy + az, 1.0 - bx * x - bz * z, byz - ax),
            (bxz - ay, byz + ax, 1.0 - bx * x - by * y))


def matrix_to_axis_angle(m):
    return quat_to_axis_angle(matrix_to_quat(m))


def matrix_to_6d(m):
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])


LONG = 4096  # rows from which columns_to_rotation works on whole coordinate rows (a take, not a frame)


def columns_to_rotation(a1, a2):
    """Gram-Schmidt: columns b1 = a1/|a1|, b2 = a2 without its b1 part, normalised, b3 = b1 x b2. Written
    with few numpy calls: the live path (online_blend) runs it once per frame on 24 joints. From LONG
    rows on (a whole take), the same arithmetic runs on one long row per coordinate instead: numpy's
    sums over an axis of 3 cost more than the arithmetic (about 7x slower on 3600 frames x 24 joints)."""
    a1, a2 = np.asarray(a1), np.asarray(a2)
    if a1.size >= 3 * LONG and a1.shape == a2.shape:
        return _columns_to_rotation_rows(a1, a2)
    b1 = a1 / np.maximum(np.sqrt((a1 * a1).sum(axis=-1, keepdims=True)), _EPS)
    a2 = a2 - (b1 * a2).sum(axis=-1, keepdims=True) * b1
    b2 = a2 / np.maximum(np.sqrt((a2 * a2).sum(axis=-1, keepdims=True)), _EPS)
    b3 = b1[..., _NEXT] * b2[..., _AFTER] - b1[..., _AFTER] * b2[..., _NEXT]
    return np.stack([b1, b2, b3], axis=-1)


def _columns_to_rotation_rows(a1, a2):
    """columns_to_rotation on (N, 3) inputs as coordinate rows x, y, z of length N."""
    x1, y1, z1 = np.moveaxis(a1.reshape(-1, 3), -1, 0)
    x2, y2, z2 = np.moveaxis(a2.reshape(-1, 3), -1, 0)
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = gram_schmidt_coordinates(x1, y1, z1, x2, y2, z2)
    out = np.empty(a1.shape[:-1] + (3, 3), np.result_type(a1, a2))
    flat = out.reshape(-1, 9)   # row-major: entry 3 r + c is column c's coordinate r
    flat[:, 0], flat[:, 3], flat[:, 6] = x1, y1, z1
    flat[:, 1], flat[:, 4], flat[:, 7] = x2, y2, z2
    flat[:, 2], flat[:, 5], flat[:, 8] = x3, y3, z3
    return out


def gram_schmidt_coordinates(x1, y1, z1, x2, y2, z2):
    """columns_to_rotation's arithmetic on arrays that each hold one coordinate of the two columns (any
    shape, e.g. rows of a take's length) -> the three columns, each as its (x, y, z) arrays."""
    n1 = np.maximum(np.sqrt(x1 * x1 + y1 * y1 + z1 * z1), _EPS)
    x1, y1, z1 = x1 / n1, y1 / n1, z1 / n1
    d = x1 * x2 + y1 * y2 + z1 * z2
    x2, y2, z2 = x2 - d * x1, y2 - d * y1, z2 - d * z1
    n2 = np.maximum(np.sqrt(x2 * x2 + y2 * y2 + z2 * z2), _EPS)
    x2, y2, z2 = x2 / n2, y2 / n2, z2 / n2
    return (x1, y1, z1), (x2, y2, z2), (y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2)


# Matrices with time as their last axis, (..., 3, 3, T): a take's products as nine long rows per matrix, which
# cost a fraction of numpy's T stacked 3x3 products (sensor_anchor, mirror_mean).
def matmul_rows(a, b):
    """a b for (..., 3, 3, T) matrices."""
    return (a[..., :, 0, None, :] * b[..., 0, None, :, :] + a[..., :, 1, None, :] * b[..., 1, None, :, :]
            + a[..., :, 2, None, :] * b[..., 2, None, :, :])


def matmul_t_rows(a, b):
    """a^T b for (..., 3, 3, T) matrices."""
    return (a[..., 0, :, None, :] * b[..., 0, None, :, :] + a[..., 1, :, None, :] * b[..., 1, None, :, :]
            + a[..., 2, :, None, :] * b[..., 2, None, :, :])


def sixd_to_matrix(d6):
    """6D (first two columns) -> rotation matrix by Gram-Schmidt."""
    d6 = np.asarray(d6, dtype=np.float64)
    return columns_to_rotation(d6[..., :3], d6[..., 3:])


def gram_schmidt(m):
    """(..., 3, 3) near-rotations (e.g. a mean of rotations) -> rotations, from their first two columns
    (the same map as sixd_to_matrix); keeps m's dtype."""
    return columns_to_rotation(m[..., :, 0], m[..., :, 1])


def quat_multiply(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conjugate(q):
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def slerp(q0, q1, t):
    """Spherical interpolation between unit quaternions (broadcasts); takes the short path."""
    q0 = normalize(q0)
    q1 = normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None] if np.ndim(t) else np.float64(t)
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    linear = sin_t < 1e-6
    safe = np.where(linear, 1.0, sin_t)
    w0 = np.where(linear, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(linear, t, np.sin(t * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)


def geodesic_angle(r1, r2):
    """Angle in radians of R1^T R2 for rotation matrices (...,3,3)."""
    r1 = np.asarray(r1, dtype=np.float64)
    r2 = np.asarray(r2, dtype=np.float64)
    rel = np.swapaxes(r1, -1, -2) @ r2
    return np.linalg.norm(matrix_to_axis_angle(rel), axis=-1)


def euler_to_matrix(angles, order):
    """Intrinsic rotations in the given axis order, e.g. 'ZXY' (BVH channel order), radians.

    R = R_order[0](a0) @ R_order[1](a1) @ R_order[2](a2).
    """
    angles = np.asarray(angles, dtype=np.float64)
    out = None
    for i, ax in enumerate(order.upper()):
        r = axis_rotation(ax, angles[..., i])
        out = r if out is None else out @ r
    return out


def axis_rotation(axis, angle):
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == "X":
        m = [o, z, z, z, c, -s, z, s, c]
    elif axis == "Y":
        m = [c, z, s, z, o, z, -s, z, c]
    elif axis == "Z":
        m = [c, -s, z, s, c, z, z, z, o]
    else:
        raise ValueError(f"unknown axis {axis!r}")
    return np.stack(m, axis=-1).reshape(angle.shape + (3, 3))


def orthonormalize(m):
    """Nearest rotation matrix (SVD), for accumulated drift or noisy input."""
    m = np.asarray(m, dtype=np.float64)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt
