"""Kinematic quantities the controller needs, in plain numpy (no dartpy here).

Tasks and limits see an :class:`ArmState` and a :class:`Reference`; how the state is filled
from DART is `engine.robot`'s job, the reference is the planner's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass
class Reference:
    """A racket's wanted motion at one instant (world frame): the targets of its tasks."""

    p: np.ndarray
    """blade centre [m]"""
    v: np.ndarray
    """blade centre velocity [m/s] (feed-forward)"""
    n: np.ndarray
    """blade normal (unit)"""
    omega: np.ndarray
    """angular velocity [rad/s] (feed-forward)"""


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
    ddq_max: np.ndarray
    """joint acceleration limits [rad/s²] (positive)"""
    dddq_max: np.ndarray
    """joint jerk limits [rad/s³] (positive)"""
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


def joint_acceleration_ratio(state: ArmState, a: np.ndarray) -> float:
    """How much of its joints' acceleration limits the arm needs, at this pose, to accelerate
    the blade centre by ``a`` [m/s²]: max_i |θ̈_i|/θ̈_max,i for the θ̈ = W J_vᵀ (J_v W J_vᵀ)⁻¹ a
    that spreads the effort over the joints by their limits (W = diag(θ̈_max²)); the normal
    is left free, and velocity-dependent terms are neglected."""
    return _joint_acceleration_ratio(state.J, state.ddq_max, a)


@numba.njit(cache=True)
def _joint_acceleration_ratio(J: np.ndarray, ddq_max: np.ndarray, a: np.ndarray) -> float:
    """:func:`joint_acceleration_ratio` from the Jacobian and the limits (compiled: the planner
    asks it for every candidate plan at every frame). The products go through the same BLAS
    routines as numpy's ``@`` and the solve through LAPACK's gesv as numpy's, so the ratio is
    the numpy expression's to the bit (tests/test_kinematics.py checks it)."""
    Jv = J[:3]
    W = ddq_max**2
    JW = Jv * W
    qdd = np.dot(JW.T, np.linalg.solve(np.dot(JW, Jv.T), a))
    return np.max(np.abs(qdd) / ddq_max)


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
