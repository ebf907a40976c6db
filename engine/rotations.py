"""Rotations for the engine and the dashboard: roll-pitch-yaw, unit quaternions (w, x, y, z),
the error between two directions, and turning one direction towards another.

Plain numpy, no DART: tasks, the planner and the webapp's scene all use these.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_Z = np.array([0.0, 0.0, 1.0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross has a large fixed cost for single vectors)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """4×4 homogeneous transform from a translation and roll-pitch-yaw."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


def quat_from_matrices(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices, shape (..., 3, 3) → (..., 4).

    Shepperd's method: each matrix uses the formula built on the largest of the trace and the
    diagonal, so small rotations (and half turns) keep full precision."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    case = np.argmax(np.stack((m00 + m11 + m22, m00, m11, m22), axis=1), axis=1)
    q = np.empty((R.shape[0], 4))
    i = case == 0
    s = 2.0 * np.sqrt(1.0 + m00[i] + m11[i] + m22[i])
    q[i] = np.stack((0.25 * s, d21[i] / s, d02[i] / s, d10[i] / s), axis=1)
    i = case == 1
    s = 2.0 * np.sqrt(1.0 + m00[i] - m11[i] - m22[i])
    q[i] = np.stack((d21[i] / s, 0.25 * s, s01[i] / s, s02[i] / s), axis=1)
    i = case == 2
    s = 2.0 * np.sqrt(1.0 + m11[i] - m00[i] - m22[i])
    q[i] = np.stack((d02[i] / s, s01[i] / s, 0.25 * s, s12[i] / s), axis=1)
    i = case == 3
    s = 2.0 * np.sqrt(1.0 + m22[i] - m00[i] - m11[i])
    q[i] = np.stack((d10[i] / s, s02[i] / s, s12[i] / s, 0.25 * s), axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(*shape, 4)


def quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation taking unit vector ``a`` onto unit vector ``b``, (w, x, y, z)."""
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:  # opposite: a half turn about any perpendicular axis
        perp = cross(a, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(perp) < 1e-6:
            perp = cross(a, np.array([0.0, 1.0, 0.0]))
        return np.array([0.0, *(perp / np.linalg.norm(perp))])
    q = np.array([1.0 + c, *cross(a, b)])
    return q / np.linalg.norm(q)


def quat_z_to(n: Sequence[float]) -> np.ndarray:
    """The smallest rotation taking +z to the direction ``n`` (any length), (w, x, y, z)."""
    n = np.asarray(n, dtype=float)
    return quat_between(_Z, n / np.linalg.norm(n))


def quat_z_axis(q: Sequence[float]) -> np.ndarray:
    """Third column of the rotation matrix of a quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def normal_error(n: np.ndarray, n_des: np.ndarray) -> np.ndarray:
    """Orientation error of a normal as a unit quaternion's vector part.

    The error quaternion is the shortest rotation from the current normal ``n`` to the wanted
    one ``n_des``: q = (1 + n·n_d, n × n_d)/√(2(1 + n·n_d)). Its vector part ε = sin(θ/2)·axis
    is perpendicular to n; for a small error ω = 2kε drives it to zero at rate k.
    """
    c = float(n @ n_des)
    if c < -1.0 + 1e-9:
        return quat_between(n, n_des)[1:]
    return cross(n, n_des) / np.sqrt(2.0 * (1.0 + c))


def rotate_towards(n: np.ndarray, nominal: np.ndarray, max_angle: float) -> tuple[np.ndarray, bool]:
    """Rotate unit ``n`` towards ``nominal`` until it is within ``max_angle`` [rad] of it.

    Returns the (unit) direction and whether it had to be limited.
    """
    nominal = nominal / np.linalg.norm(nominal)
    c = float(np.clip(n @ nominal, -1.0, 1.0))
    if float(np.arccos(c)) <= max_angle:
        return n, False
    axis = cross(nominal, n)
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        return nominal.copy(), True
    axis /= norm
    limited = nominal * np.cos(max_angle) + cross(axis, nominal) * np.sin(max_angle)
    return limited / np.linalg.norm(limited), True
