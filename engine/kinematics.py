"""Kinematic quantities the controller needs, in plain numpy (no dartpy here).

Tasks and limits see an :class:`ArmState`; how it is filled from DART is `engine.robot`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of two (n, 3) arrays."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def manipulability_and_gradient(J: np.ndarray) -> tuple[float, np.ndarray]:
    """m = √det(JJᵀ) and ∂m/∂θ for a chain of revolute joints.

    ∂m/∂θ_k = m · tr((JJᵀ)⁻¹ J ∂Jᵀ/∂θ_k) = m · Σ_i X_i · ∂J_i/∂θ_k with X = (JJᵀ)⁻¹J. Putting
    :func:`jacobian_derivatives` into the sum and using a·(b×c) = b·(c×a), the terms with
    i ≥ k are z_k · (v_i × X_i^v + z_i × X_i^ω) and those with i < k are
    v_k · (X_i^v × z_i): a suffix and a prefix sum, O(n) instead of O(n²) work.
    """
    JJt = J @ J.T
    det = np.linalg.det(JJt)
    if det <= 1e-24:
        return 0.0, np.zeros(J.shape[1])
    m = float(np.sqrt(det))
    X = np.linalg.solve(JJt, J)
    # one batched cross product of the pairs (v_i, X_i^v), (z_i, X_i^ω), (X_i^v, z_i)
    a = np.stack((J[:3], J[3:], X[:3]), axis=1)  # (3 coords, 3 pairs, n)
    b = np.stack((X[:3], X[3:], J[3:]), axis=1)
    r = a[_I1] * b[_I2] - a[_I2] * b[_I1]  # (3, 3, n)
    c = r[:, 0] + r[:, 1]  # (3, n)
    d = r[:, 2]
    suffix = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]  # Σ_{i ≥ k} c_i
    prefix = np.cumsum(d, axis=1) - d  # Σ_{i < k} d_i
    grad = (J[3:] * suffix).sum(axis=0) + (J[:3] * prefix).sum(axis=0)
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
    one ``n_des``; its vector part ε = sin(θ/2)·axis lies in the blade plane. For a small error
    ω = 2kε drives it to zero at rate k.
    """
    q = quat_between(n, n_des)
    return q[1:]


def slerp_normal(a: np.ndarray, b: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotate unit vector ``a`` towards ``b`` by fraction ``s``.

    Returns (the rotated vector, the unit rotation axis, the full angle [rad]).
    """
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    angle = float(np.arccos(c))
    axis = cross(a, b)
    norm = np.linalg.norm(axis)
    if norm < 1e-9 or angle < 1e-9:
        return b.copy() if s >= 1.0 else a.copy(), np.zeros(3), 0.0
    axis = axis / norm
    th = angle * s
    rotated = a * np.cos(th) + cross(axis, a) * np.sin(th) + axis * np.dot(axis, a) * (
        1 - np.cos(th)
    )
    return rotated, axis, angle
