"""3-vectors and 3x3 matrices as tuples of Python floats: the live path's one-frame arithmetic.

A live push works on a handful of vectors and matrices. numpy spends 1-3 microseconds on each call
whatever its size, several times what a 3x3 product costs in plain Python (0.8 against 1.5 us, a norm
0.06 against 2.6 us on the development VM), so the per-frame IK, forward kinematics and fusion use
these instead. A matrix is a tuple of three rows; a vector a tuple of three floats. The whole-take
paths stay in numpy, and the tests check that both give the same numbers.
"""
import math


def mm(a, b):
    """a @ b."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = a
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = b
    return ((a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8),
            (a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8),
            (a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8))


def mtm(a, b):
    """a^T @ b."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = a
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = b
    return ((a0 * b0 + a3 * b3 + a6 * b6, a0 * b1 + a3 * b4 + a6 * b7, a0 * b2 + a3 * b5 + a6 * b8),
            (a1 * b0 + a4 * b3 + a7 * b6, a1 * b1 + a4 * b4 + a7 * b7, a1 * b2 + a4 * b5 + a7 * b8),
            (a2 * b0 + a5 * b3 + a8 * b6, a2 * b1 + a5 * b4 + a8 * b7, a2 * b2 + a5 * b5 + a8 * b8))


def mv(m, v):
    """m @ v."""
    x, y, z = v
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = m
    return (a0 * x + a1 * y + a2 * z, a3 * x + a4 * y + a5 * z, a6 * x + a7 * y + a8 * z)


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def unit(a):
    """(a / |a| (guarded at 1e-12), |a|)."""
    n = norm(a)
    d = max(n, 1e-12)
    return (a[0] / d, a[1] / d, a[2] / d), n


def column(m, i):
    return (m[0][i], m[1][i], m[2][i])


def rodrigues(axis, angle):
    """The rotation by `angle` about the unit `axis`: c I + s [k]x + (1 - c) k k^T."""
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = axis
    t = 1.0 - c
    sx, sy, sz = s * x, s * y, s * z
    return ((t * x * x + c, t * x * y - sz, t * x * z + sy),
            (t * y * x + sz, t * y * y + c, t * y * z - sx),
            (t * z * x - sy, t * z * y + sx, t * z * z + c))


def rotation_between(a, b):
    """The minimal rotation taking direction a to direction b."""
    ua, _ = unit(a)
    ub, _ = unit(b)
    axis, s = unit(cross(ua, ub))
    return rodrigues(axis, math.atan2(s, dot(ua, ub)))


def clip(x, low, high):
    return min(max(x, low), high)
