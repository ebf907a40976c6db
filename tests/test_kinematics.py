"""Jacobians and the manipulability gradient against finite differences on the real DART arm."""

import numpy as np
import pytest

from engine.kinematics import (
    _joint_acceleration_ratio,
    jacobian_derivatives,
    manipulability,
    manipulability_gradient,
    manipulability_gradient_reference,
)
from engine.params import Params
from engine.rotations import normal_error, quat_from_matrices
from engine.world import World

EPS = 1e-6


@pytest.fixture(scope="module")
def world():
    return World(Params())


def configurations(arm, k=5, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = arm.q_min, arm.q_max
    yield arm.home
    for _ in range(k):
        yield lo + (hi - lo) * rng.uniform(0.1, 0.9, lo.size)


def rotation_log(R):
    """Rotation vector of R (small angles)."""
    q = quat_from_matrices(R)
    return 2.0 * q[1:] * np.sign(q[0])


def central_difference(arm, q, f):
    """∂f/∂θ_k at ``q`` by central differences: ``f(state(q + ε e_k), state(q − ε e_k))``
    returns the difference, the result stacks the derivatives along a new first axis (k)."""
    out = []
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = EPS
        arm.set_positions(q + dq)
        plus = arm.read_state()
        arm.set_positions(q - dq)
        minus = arm.read_state()
        out.append(np.asarray(f(plus, minus)) / (2 * EPS))
    arm.set_positions(q)
    return np.array(out)


@pytest.mark.parametrize("which", [0, 1])
def test_racket_jacobian_matches_finite_differences(world, which):
    arm = world.arms[which]
    for q in configurations(arm):
        arm.set_positions(q)
        s = arm.read_state()
        J_fd = central_difference(
            arm,
            q,
            lambda sp, sm: np.r_[
                sp.p_racket - sm.p_racket, rotation_log(sp.R_racket @ sm.R_racket.T)
            ],
        ).T
        np.testing.assert_allclose(s.J, J_fd, atol=1e-6)


def test_point_jacobian_of_the_wrist(world):
    arm = world.arms[0]
    for q in configurations(arm, 3):
        arm.set_positions(q)
        s = arm.read_state()
        fd = central_difference(arm, q, lambda sp, sm: sp.p_wrist - sm.p_wrist).T
        np.testing.assert_allclose(s.point_jacobian(s.p_wrist), fd, atol=1e-6)


def test_jacobian_derivatives_match_finite_differences(world):
    arm = world.arms[1]
    for q in configurations(arm, 3, seed=4):
        arm.set_positions(q)
        H = jacobian_derivatives(arm.read_state().J)
        fd = central_difference(arm, q, lambda sp, sm: sp.J - sm.J)  # (k, 6, n)
        np.testing.assert_allclose(H, fd, atol=1e-6)


@pytest.mark.parametrize("which", [0, 1])
def test_manipulability_gradient_matches_finite_differences(world, which):
    arm = world.arms[which]
    for q in configurations(arm, 5, seed=which):
        arm.set_positions(q)
        J = arm.read_state().J
        grad = manipulability_gradient(J)
        fd = central_difference(arm, q, lambda sp, sm: manipulability(sp.J) - manipulability(sm.J))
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


def test_compiled_joint_acceleration_ratio_is_the_numpy_expressions_to_the_bit():
    rng = np.random.default_rng(4)
    for n in (6, 7):
        for _ in range(2000):
            J = rng.normal(size=(6, n)) * rng.uniform(0.1, 2.0)
            ddq_max = rng.uniform(1.0, 50.0, size=n)
            a = rng.normal(size=3) * 10 ** rng.uniform(-1, 2)
            JW = J[:3] * ddq_max**2
            qdd = JW.T @ np.linalg.solve(JW @ J[:3].T, a)
            assert _joint_acceleration_ratio(J, ddq_max, a) == np.max(np.abs(qdd) / ddq_max)
