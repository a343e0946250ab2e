"""Frames and conventions in one place: NED inertial, FRD body, quaternions in MAVLink's w,x,y,z.

R maps body (FRD) vectors to NED and is stored row-major as a 9-tuple, as the core expects.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


def skew(a: Vec3) -> Mat3:
    """S(a) of the paper's notation, row-major: S(a) b = a x b."""
    return (0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)


def cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def mat_vec(m: Mat3, v: Vec3) -> Vec3:
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def rotation_from_q_wxyz(q_wxyz: tuple[float, float, float, float]) -> Mat3:
    """Body-to-NED rotation from a MAVLink attitude quaternion (w, x, y, z), normalized first.

    Raises ValueError for a quaternion of zero or non-finite norm.
    """
    w, x, y, z = q_wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 1e-6):
        raise ValueError(f"quaternion of norm {n} is not an attitude")
    w, x, y, z = w / n, x / n, y / n, z / n
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )


def q_wxyz_from_rotation(r: Mat3) -> tuple[float, float, float, float]:
    """Inverse of ``rotation_from_q_wxyz`` (Shepperd's method), with w >= 0."""
    tr = r[0] + r[4] + r[8]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (r[7] - r[5]) / s, (r[2] - r[6]) / s, (r[3] - r[1]) / s)
    elif r[0] > r[4] and r[0] > r[8]:
        s = math.sqrt(1.0 + r[0] - r[4] - r[8]) * 2.0
        q = ((r[7] - r[5]) / s, 0.25 * s, (r[1] + r[3]) / s, (r[2] + r[6]) / s)
    elif r[4] > r[8]:
        s = math.sqrt(1.0 + r[4] - r[0] - r[8]) * 2.0
        q = ((r[2] - r[6]) / s, (r[1] + r[3]) / s, 0.25 * s, (r[5] + r[7]) / s)
    else:
        s = math.sqrt(1.0 + r[8] - r[0] - r[4]) * 2.0
        q = ((r[3] - r[1]) / s, (r[2] + r[6]) / s, (r[5] + r[7]) / s, 0.25 * s)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def yaw_rad(r: Mat3) -> float:
    """Heading of the body x axis in the NED horizontal plane (ZYX Euler yaw)."""
    return math.atan2(r[3], r[0])
