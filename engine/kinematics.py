"""Kinematic quantities the controller needs, in plain numpy (no dartpy here).

Tasks and limits see an :class:`ArmState`; how it is filled from DART is `engine.robot`'s job.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass
class ArmState:
    """What the controller knows of one arm at one instant (from its joint encoders).

    Jacobians are geometric, world frame, at the blade centre, with **linear rows first**
    (DART's own order is angular first; `engine.robot` reorders).
    """

    q: np.ndarray
    """joint positions [rad], shape (n,)"""
    dq: np.ndarray
    """joint velocities [rad/s], shape (n,)"""
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    """joint velocity limits [rad/s] (positive)"""
    p_racket: np.ndarray
    """blade centre [m], world frame"""
    R_racket: np.ndarray
    """racket orientation, world frame; column 2 is the blade normal"""
    J: np.ndarray
    """6×n geometric Jacobian at the blade centre, rows (v, ω)"""
    p_wrist: np.ndarray
    """origin of the tip link [m] (the wrist, for the separation task)"""
    v_racket: np.ndarray
    """blade centre velocity [m/s]"""
    w_racket: np.ndarray
    """racket angular velocity [rad/s]"""

    @property
    def normal(self) -> np.ndarray:
        return self.R_racket[:, 2]

    def point_jacobian(self, p: np.ndarray) -> np.ndarray:
        """3×n linear Jacobian of a point ``p`` [m] fixed to the racket's body."""
        r = p - self.p_racket
        # v(p) = v + ω × r = v − [r]× ω
        return self.J[:3] - skew_stack(r[None, :])[0] @ self.J[3:]


def rpy_matrix(rpy: tuple[float, float, float] | np.ndarray) -> np.ndarray:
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


def transform(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross has a large fixed cost for single vectors)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def skew_stack(z: np.ndarray) -> np.ndarray:
    """[z_k]× for each row z_k of an (n, 3) array: shape (n, 3, 3)."""
    S = np.zeros((z.shape[0], 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -z[:, 2], z[:, 1]
    S[:, 1, 0], S[:, 1, 2] = z[:, 2], -z[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -z[:, 1], z[:, 0]
    return S


def jacobian_derivatives(J: np.ndarray) -> np.ndarray:
    """∂J/∂θ_k for a serial chain of revolute joints, from J alone: shape (n, 6, n).

    With columns J_i = (v_i, z_i) (v_i = z_i × (p − p_i)): for k ≤ i the rotation of joint k
    turns column i rigidly, ∂v_i/∂θ_k = z_k × v_i and ∂z_i/∂θ_k = z_k × z_i; for k > i only the
    point p moves, ∂v_i/∂θ_k = z_i × v_k and ∂z_i/∂θ_k = 0.
    """
    n = J.shape[1]
    Jv, Jz = J[:3], J[3:]
    S = skew_stack(Jz.T)  # S[k] = [z_k]×
    zk_x_v = S @ Jv  # [k, :, i] = z_k × v_i
    zk_x_z = S @ Jz  # [k, :, i] = z_k × z_i
    zi_x_vk = (S @ Jv).transpose(2, 1, 0)  # [k, :, i] = z_i × v_k
    upper = np.triu(np.ones((n, n), dtype=bool))[:, None, :]  # k ≤ i
    H = np.empty((n, 6, n))
    H[:, :3, :] = np.where(upper, zk_x_v, zi_x_vk)
    H[:, 3:, :] = np.where(upper, zk_x_z, 0.0)
    return H


def manipulability(J: np.ndarray) -> float:
    """Yoshikawa's measure √det(JJᵀ); the report's η₃ is its negative."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


@numba.njit(cache=True)
def manipulability_and_gradient(J: np.ndarray) -> tuple[float, np.ndarray]:
    """m = √det(JJᵀ) and ∂m/∂θ for a chain of revolute joints (compiled: it runs every tick).

    ∂m/∂θ_k = m · tr((JJᵀ)⁻¹ J ∂Jᵀ/∂θ_k) = m · Σ_i X_i · ∂J_i/∂θ_k with X = (JJᵀ)⁻¹J. Putting
    :func:`jacobian_derivatives` into the sum and using a·(b×c) = b·(c×a), the terms with
    i ≥ k are z_k · c_i with c_i = v_i × X_i^v + z_i × X_i^ω, and those with i < k are
    v_k · d_i with d_i = X_i^v × z_i: a suffix and a prefix sum, O(n) instead of O(n²).
    """
    n = J.shape[1]
    grad = np.zeros(n)
    JJt = J @ J.T
    det = np.linalg.det(JJt)
    if det <= 1e-24:
        return 0.0, grad
    m = np.sqrt(det)
    X = np.linalg.solve(JJt, J)
    c = np.empty((n, 3))
    d = np.empty((n, 3))
    for i in range(n):
        v0, v1, v2 = J[0, i], J[1, i], J[2, i]
        z0, z1, z2 = J[3, i], J[4, i], J[5, i]
        a0, a1, a2 = X[0, i], X[1, i], X[2, i]
        b0, b1, b2 = X[3, i], X[4, i], X[5, i]
        c[i, 0] = v1 * a2 - v2 * a1 + z1 * b2 - z2 * b1
        c[i, 1] = v2 * a0 - v0 * a2 + z2 * b0 - z0 * b2
        c[i, 2] = v0 * a1 - v1 * a0 + z0 * b1 - z1 * b0
        d[i, 0] = a1 * z2 - a2 * z1
        d[i, 1] = a2 * z0 - a0 * z2
        d[i, 2] = a0 * z1 - a1 * z0
    s0 = s1 = s2 = 0.0
    for k in range(n - 1, -1, -1):  # Σ_{i ≥ k} c_i
        s0 += c[k, 0]
        s1 += c[k, 1]
        s2 += c[k, 2]
        grad[k] = J[3, k] * s0 + J[4, k] * s1 + J[5, k] * s2
    s0 = s1 = s2 = 0.0
    for k in range(n):  # Σ_{i < k} d_i
        grad[k] += J[0, k] * s0 + J[1, k] * s1 + J[2, k] * s2
        s0 += d[k, 0]
        s1 += d[k, 1]
        s2 += d[k, 2]
    return m, m * grad


def manipulability_gradient(J: np.ndarray) -> np.ndarray:
    """∂/∂θ of √det(JJᵀ)."""
    return manipulability_and_gradient(J)[1]


def manipulability_gradient_reference(J: np.ndarray) -> np.ndarray:
    """The same gradient from the full tensor ∂J/∂θ (slow; for tests)."""
    JJt = J @ J.T
    m = np.sqrt(max(np.linalg.det(JJt), 0.0))
    H = jacobian_derivatives(J)  # (n, 6, n)
    X = np.linalg.solve(JJt, J)
    return m * np.einsum("ij,kij->k", X, H)


# ----------------------------------------------------------------------------------------------
# Unit quaternions (w, x, y, z)
# ----------------------------------------------------------------------------------------------


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array(
            [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array(
            [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array(
            [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array(
            [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
        )
    return q / np.linalg.norm(q)


def quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation taking unit vector ``a`` onto unit vector ``b``."""
    c = float(np.dot(a, b))
    axis = cross(a, b)
    if c < -1.0 + 1e-9:  # opposite: any perpendicular axis
        perp = cross(a, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(perp) < 1e-6:
            perp = cross(a, np.array([0.0, 1.0, 0.0]))
        perp /= np.linalg.norm(perp)
        return np.array([0.0, *perp])
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def normal_error(n: np.ndarray, n_des: np.ndarray) -> np.ndarray:
    """Orientation error of the blade normal as a unit quaternion's vector part.

    The error quaternion is the shortest rotation from the current normal ``n`` to the wanted
    one ``n_des``: q = (1 + n·n_d, n × n_d)/√(2(1 + n·n_d)). Its vector part ε = sin(θ/2)·axis
    lies in the blade plane; for a small error ω = 2kε drives it to zero at rate k.
    """
    c = float(n @ n_des)
    if c < -1.0 + 1e-9:
        return quat_between(n, n_des)[1:]
    return cross(n, n_des) / np.sqrt(2.0 * (1.0 + c))


def slerp_normal(a: np.ndarray, b: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotate unit vector ``a`` towards ``b`` by fraction ``s`` (about their common normal).

    Returns (the rotated vector, the unit rotation axis, the full angle [rad]).
    """
    c = float(np.clip(a @ b, -1.0, 1.0))
    angle = math.acos(c)
    axis = cross(a, b)
    norm = math.sqrt(float(axis @ axis))
    if norm < 1e-9 or angle < 1e-9:
        return (b.copy() if s >= 1.0 else a.copy()), np.zeros(3), 0.0
    axis /= norm
    th = angle * s
    # Rodrigues with axis ⊥ a: a cos θ + (axis × a) sin θ
    rotated = a * math.cos(th) + cross(axis, a) * math.sin(th)
    return rotated, axis, angle
