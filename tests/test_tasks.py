"""Every task and limit of the QP: its rows against the report's formula, and its Jacobian
against finite differences of its own error (or value) on the real DART arm."""

from dataclasses import replace

import numpy as np
import pytest

from engine.controller import ArmController
from engine.kinematics import Reference
from engine.limits import BladeHeight, JointLimits, Separation
from engine.params import ControllerParams, Params
from engine.rotations import normal_error
from engine.tasks import NormalTask, PositionTask
from engine.world import World

EPS = 1e-6
CP = ControllerParams(limits="velocity")  # the report's law: −k₁η₁ as it stands
ROBOT = ControllerParams(limits="robot")


@pytest.fixture(scope="module")
def world():
    return World(Params())


def states_around(arm, q):
    """State at q, and the central-difference pairs (q ± ε e_k) for every joint k."""
    arm.set_positions(q)
    centre = arm.read_state()
    pairs = []
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = EPS
        arm.set_positions(q + dq)
        plus = arm.read_state()
        arm.set_positions(q - dq)
        minus = arm.read_state()
        pairs.append((plus, minus))
    arm.set_positions(q)
    return centre, pairs


def fd(pairs, f):
    """∂f/∂θ, (dim × n), by central differences."""
    return np.array([(f(p) - f(m)) / (2 * EPS) for p, m in pairs]).T


def poses(arm, k=4, seed=0):
    rng = np.random.default_rng(seed)
    yield arm.home
    for _ in range(k):
        yield arm.q_min + (arm.q_max - arm.q_min) * rng.uniform(0.15, 0.85, arm.q_min.size)


def test_position_task_rows_and_jacobian(world):
    arm = world.arms[0]
    task = PositionTask()
    for q in poses(arm):
        s, pairs = states_around(arm, q)
        ref = Reference(
            s.p_racket + np.array([0.02, -0.01, 0.03]),
            np.array([0.1, 0.2, -0.3]),
            s.normal,
            np.zeros(3),
        )
        task.set_target(ref)
        rows = task.rows(s, CP)
        np.testing.assert_allclose(rows.jacobian, s.J[:3])
        np.testing.assert_allclose(rows.target, ref.v - CP.k1 * (s.p_racket - ref.p))
        np.testing.assert_allclose(task.jacobian(s), fd(pairs, task.error), atol=1e-6)


def test_under_the_arms_limits_a_large_error_is_closed_by_the_square_root_law(world):
    s = world.arms[0].read_state()
    task = PositionTask()
    a = ROBOT.correction_acceleration
    near = np.array([0.002, 0.0, 0.0])  # √(2a/‖e‖) > k₁: the report's gain
    far = np.array([0.3, -0.4, 0.0])  # ‖e‖ = 0.5 m: k = √(2a/0.5)
    for offset, k in ((near, ROBOT.k1), (far, np.sqrt(2 * a / 0.5))):
        assert (k < ROBOT.k1) == (offset is far)
        ref = Reference(s.p_racket - offset, np.zeros(3), s.normal, np.zeros(3))
        task.set_target(ref)
        np.testing.assert_allclose(task.rows(s, ROBOT).target, -k * offset, atol=1e-12)
    # the report's law ignores the arm: the full k₁ on the large error
    np.testing.assert_allclose(task.rows(s, CP).target, -CP.k1 * far, atol=1e-12)


def test_normal_task_rows_and_jacobian(world):
    arm = world.arms[1]
    task = NormalTask()
    for q in poses(arm):
        s, pairs = states_around(arm, q)
        # the formula, away from the target
        tilted = s.normal + np.array([0.1, -0.05, 0.02])
        ref = Reference(
            s.p_racket, np.zeros(3), tilted / np.linalg.norm(tilted), np.array([0.3, 0, 1])
        )
        task.set_target(ref)
        rows = task.rows(s, CP)
        B = s.R_racket[:, :2].T
        eps = normal_error(s.normal, ref.n)
        np.testing.assert_allclose(rows.jacobian, B @ s.J[3:])
        np.testing.assert_allclose(rows.target, B @ (ref.omega + 2 * CP.k1_orientation * eps))
        # the base class's form of the same rows: feed-forward − k η₁
        np.testing.assert_allclose(
            rows.target, task.feed_forward(s) - CP.k1_orientation * task.error(s), atol=1e-12
        )
        # at the target its Jacobian is the derivative of its error
        task.set_target(Reference(s.p_racket, np.zeros(3), s.normal.copy(), np.zeros(3)))
        np.testing.assert_allclose(task.error(s), 0.0, atol=1e-12)
        np.testing.assert_allclose(task.jacobian(s), fd(pairs, task.error), atol=1e-5)


def test_joint_limit_rows_and_jacobian(world):
    arm = world.arms[0]
    lim = JointLimits(7)
    for q in poses(arm):
        s, pairs = states_around(arm, q)
        rows = lim.rows(s, None, CP)
        np.testing.assert_allclose(rows.value, np.r_[s.q - s.q_min, s.q_max - s.q])
        np.testing.assert_allclose(rows.bound, CP.joint_margin_rad)
        f = lambda st: np.r_[st.q - st.q_min, st.q_max - st.q]  # noqa: E731
        np.testing.assert_allclose(rows.jacobian, fd(pairs, f), atol=1e-8)


def separation_gap(state, other, blade, wrist):
    spheres = [(state.p_racket, blade), (state.p_wrist, wrist)]
    theirs = [(other.p_racket, blade), (other.p_wrist, wrist)]
    return min(np.linalg.norm(a - b) - ra - rb for a, ra in spheres for b, rb in theirs)


def test_separation_rows_and_jacobian(world):
    arm, other_arm = world.arms
    lim = Separation(0.075)
    other = other_arm.read_state()
    for q in poses(arm):
        s, pairs = states_around(arm, q)
        rows = lim.rows(s, other, CP)
        gap = separation_gap(s, other, 0.075, CP.wrist_radius_m)
        assert rows.value[0] == pytest.approx(gap)
        assert rows.bound[0] == CP.separation_m
        f = lambda st: np.array([lim.rows(st, other, CP).value[0]])  # noqa: E731
        np.testing.assert_allclose(rows.jacobian, fd(pairs, f), atol=1e-6)
    assert lim.rows(s, None, CP) is None  # no other arm: no rows


def test_blade_height_rows_and_jacobian(world):
    arm = world.arms[0]
    lim = BladeHeight()
    for q in poses(arm):
        s, pairs = states_around(arm, q)
        rows = lim.rows(s, None, CP)
        assert rows.value[0] == s.p_racket[2] and rows.bound[0] == CP.racket_z_min_m
        f = lambda st: st.p_racket[2:3]  # noqa: E731
        np.testing.assert_allclose(rows.jacobian, fd(pairs, f), atol=1e-6)


def test_a_gain_edit_changes_the_numbers_without_rebuilding_the_controller(world):
    s = world.arms[0].read_state()
    ctrl = ArmController(CP, 7, blade_radius=0.075)
    tasks = ctrl.tasks
    ref = Reference(s.p_racket + np.array([0.05, 0, 0]), np.zeros(3), s.normal, np.zeros(3))
    dq_a, _ = ctrl.step(s, ref, None)
    ctrl.configure(replace(CP, k1=2 * CP.k1))
    assert ctrl.tasks is tasks
    dq_b, _ = ctrl.step(s, ref, None)
    assert not np.allclose(dq_a, dq_b)


def test_the_two_blades_keep_their_separation(world):
    """Both rackets are sent to the same point between them: the separation limit holds them
    ``separation_m`` apart (up to the creep its heavy slack allows)."""
    world.reset()
    cp = ControllerParams()
    ctrls = [ArmController(cp, 7, blade_radius=0.075) for _ in range(2)]
    states = [a.read_state() for a in world.arms]
    meet = (states[0].p_racket + states[1].p_racket) / 2
    gaps = []
    for _ in range(1500):
        states = [a.read_state() for a in world.arms]
        for i, ctrl in enumerate(ctrls):
            ref = Reference(meet, np.zeros(3), states[i].normal, np.zeros(3))
            dq, info = ctrl.step(states[i], ref, states[1 - i])
            assert info.found
            world.command(i, dq)
        world.step()
        gaps.append(separation_gap(states[0], states[1], 0.075, cp.wrist_radius_m))
    assert gaps[0] > cp.separation_m + 0.1  # they started well apart
    assert min(gaps) > cp.separation_m - 0.005
    assert abs(gaps[-1] - cp.separation_m) < 0.01  # and closed in as far as allowed
