"""Jacobians and the manipulability gradient against finite differences on the real DART arm."""

from pathlib import Path

import numpy as np
import pytest

from engine.kinematics import (
    jacobian_derivatives,
    manipulability,
    manipulability_gradient,
    manipulability_gradient_reference,
    normal_error,
    quat_from_matrix,
)
from engine.params import Params
from engine.world import World

ROOT = Path(__file__).resolve().parent.parent
EPS = 1e-6


@pytest.fixture(scope="module")
def world():
    return World(Params(), ROOT)


def configurations(arm, k=5, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = arm.q_min, arm.q_max
    yield arm.home
    for _ in range(k):
        yield lo + (hi - lo) * rng.uniform(0.1, 0.9, lo.size)


def rotation_log(R):
    """Rotation vector of R (small angles)."""
    q = quat_from_matrix(R)
    return 2.0 * q[1:] * np.sign(q[0])


@pytest.mark.parametrize("which", [0, 1])
def test_racket_jacobian_matches_finite_differences(world, which):
    arm = world.arms[which]
    for q in configurations(arm):
        arm.set_positions(q)
        s = arm.read_state()
        J_fd = np.zeros_like(s.J)
        for k in range(q.size):
            dq = np.zeros(q.size)
            dq[k] = EPS
            arm.set_positions(q + dq)
            sp = arm.read_state()
            arm.set_positions(q - dq)
            sm = arm.read_state()
            J_fd[:3, k] = (sp.p_racket - sm.p_racket) / (2 * EPS)
            J_fd[3:, k] = rotation_log(sp.R_racket @ sm.R_racket.T) / (2 * EPS)
        np.testing.assert_allclose(s.J, J_fd, atol=1e-6)


def test_point_jacobian_of_the_wrist(world):
    arm = world.arms[0]
    for q in configurations(arm, 3):
        arm.set_positions(q)
        s = arm.read_state()
        Jw = s.point_jacobian(s.p_wrist)
        for k in range(q.size):
            dq = np.zeros(q.size)
            dq[k] = EPS
            arm.set_positions(q + dq)
            p_plus = arm.read_state().p_wrist
            arm.set_positions(q - dq)
            p_minus = arm.read_state().p_wrist
            np.testing.assert_allclose(Jw[:, k], (p_plus - p_minus) / (2 * EPS), atol=1e-6)


def test_jacobian_derivatives_match_finite_differences(world):
    arm = world.arms[1]
    for q in configurations(arm, 3, seed=4):
        arm.set_positions(q)
        H = jacobian_derivatives(arm.read_state().J)
        for k in range(q.size):
            dq = np.zeros(q.size)
            dq[k] = EPS
            arm.set_positions(q + dq)
            Jp = arm.read_state().J
            arm.set_positions(q - dq)
            Jm = arm.read_state().J
            np.testing.assert_allclose(H[k], (Jp - Jm) / (2 * EPS), atol=1e-6)


@pytest.mark.parametrize("which", [0, 1])
def test_manipulability_gradient_matches_finite_differences(world, which):
    arm = world.arms[which]
    for q in configurations(arm, 5, seed=which):
        arm.set_positions(q)
        J = arm.read_state().J
        grad = manipulability_gradient(J)
        fd = np.zeros(q.size)
        for k in range(q.size):
            dq = np.zeros(q.size)
            dq[k] = EPS
            arm.set_positions(q + dq)
            mp = manipulability(arm.read_state().J)
            arm.set_positions(q - dq)
            mm = manipulability(arm.read_state().J)
            fd[k] = (mp - mm) / (2 * EPS)
        np.testing.assert_allclose(grad, fd, atol=1e-6)
        np.testing.assert_allclose(grad, manipulability_gradient_reference(J), atol=1e-10)


def test_normal_error_is_the_quaternion_vector_part():
    n = np.array([0.0, 0.0, 1.0])
    for angle in (0.0, 0.1, 1.0, 2.5):
        target = np.array([np.sin(angle), 0.0, np.cos(angle)])
        e = normal_error(n, target)
        # rotation about +y by `angle`: vector part sin(angle/2)·ŷ, in the blade plane
        np.testing.assert_allclose(e, [0.0, np.sin(angle / 2), 0.0], atol=1e-12)
        assert abs(e @ n) < 1e-12
