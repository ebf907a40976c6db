"""The per-arm QP of §III-B: its form, its limits, its slacks and its solvers."""

from dataclasses import replace

import numpy as np
import pytest
import qpsolvers

from engine.controller import ArmController
from engine.kinematics import Reference
from engine.limits import BladeHeight, JointLimits, Separation
from engine.params import ControllerParams, Params
from engine.qp import build_qp
from engine.solver import QPSolver, SolverUnavailable
from engine.tasks import NormalTask, PositionTask
from engine.world import World


@pytest.fixture()
def world():
    return World(Params())


def reference_at(state, offset=(0.0, 0.0, 0.0), normal=None):
    n = state.normal if normal is None else np.asarray(normal, float) / np.linalg.norm(normal)
    return Reference(state.p_racket + np.asarray(offset), np.zeros(3), n, np.zeros(3))


def qp(cp: ControllerParams, state, ref, other=None, n=7, blade=0.075):
    """The controller's tasks and limits, targets set to ``ref``, built into one QP."""
    tasks = [PositionTask(), NormalTask()]
    for task in tasks:
        task.set_target(ref)
    limits = [JointLimits(n), Separation(blade), BladeHeight()]
    built = build_qp(tasks, limits, state, other, cp)
    return built.problem, built.layout


def test_qp_has_the_reports_form(world):
    cp = replace(ControllerParams(), limits="velocity")  # the report's QP, nothing added
    s = world.arms[0].read_state()
    other = world.arms[1].read_state()
    ref = reference_at(s, (0.05, 0.0, 0.02))
    pb, lay = qp(cp, s, ref, other)
    assert (lay.n, lay.n_eq, lay.n_ineq) == (7, 5, 16)
    assert pb.P.shape == (28, 28) and np.allclose(pb.P, np.diag(np.diag(pb.P)))
    np.testing.assert_allclose(np.diag(pb.P)[lay.dq], 2 * np.array(cp.joint_weights))
    np.testing.assert_allclose(np.diag(pb.P)[lay.nu1], 2 * cp.w1)
    np.testing.assert_allclose(np.diag(pb.P)[lay.nu2], 2 * cp.w2)
    # linear term: the manipulability gradient (η₃ = −√det JJᵀ), nothing on the slacks
    assert np.linalg.norm(pb.q[lay.dq]) > 0 and np.all(pb.q[lay.n :] == 0)
    # equality rows: [∂η₁/∂θ, I, 0]; right-hand side −k₁ e (+ feed-forward, zero here)
    np.testing.assert_allclose(pb.A[:, lay.nu1], np.eye(5))
    np.testing.assert_allclose(pb.A[:3, lay.dq], s.J[:3])
    np.testing.assert_allclose(pb.b[:3], -cp.k1 * (s.p_racket - ref.p))
    assert np.all(pb.A[:, lay.nu2] == 0)
    # inequality rows: −∂η₂/∂θ θ̇ − ν₂ ≤ k₂(η₂ − b₂)
    np.testing.assert_allclose(pb.G[:, lay.nu2], -np.eye(16))
    np.testing.assert_allclose(pb.G[:7, lay.dq], -np.eye(7))
    np.testing.assert_allclose(pb.h[:7], cp.k2 * (s.q - s.q_min - cp.joint_margin_rad))
    # joint velocity limits are hard bounds; ν₂ ≥ 0
    np.testing.assert_allclose(pb.ub[lay.dq], s.dq_max)
    np.testing.assert_allclose(pb.lb[lay.dq], -s.dq_max)
    assert np.all(pb.lb[lay.nu2] == 0)


def test_under_the_arms_limits_the_bounds_and_approach_rates_are_the_arms(world):
    from engine.limits import CommandHistory, command_bounds

    cp = ControllerParams()
    assert cp.limits == "robot"
    s = world.arms[0].read_state()
    ref = reference_at(s, (0.05, 0.0, 0.02))
    pb, _ = qp(cp, s, ref, world.arms[1].read_state())
    # the inequality rows cap the approach to a bound by what the arm can brake
    gap = s.q - s.q_min - cp.joint_margin_rad
    brake = cp.braking * s.ddq_max
    np.testing.assert_allclose(pb.h[:7], np.minimum(cp.k2 * gap, np.sqrt(2 * brake * gap)))
    # the hard bounds are the command bounds: from rest, one tick of jerk
    bounds, fallback = command_bounds(s, CommandHistory.at_rest(7, 0.001), cp)
    built = build_qp([], [], s, None, cp, bounds)
    np.testing.assert_allclose(built.problem.ub[:7], s.dddq_max * 1e-6)
    np.testing.assert_allclose(built.problem.lb[:7], -s.dddq_max * 1e-6)
    assert not fallback.any()


def test_build_qp_is_pure(world):
    s = world.arms[0].read_state()
    ref = reference_at(s, (0.03, 0.01, 0.0))
    a, _ = qp(ControllerParams(), s, ref)
    b, _ = qp(ControllerParams(), s, ref)
    for name in ("P", "q", "G", "h", "A", "b", "lb", "ub"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_feasible_task_needs_no_slack(world):
    s = world.arms[0].read_state()
    ref = reference_at(s, (0.01, 0.0, 0.0))
    pb, lay = qp(ControllerParams(), s, ref, world.arms[1].read_state())
    x = qpsolvers.solve_problem(pb, solver="daqp").x
    target = pb.b[:3]
    achieved = s.J[:3] @ x[lay.dq]
    assert np.linalg.norm(x[lay.nu1]) < 1e-3 * np.linalg.norm(target)
    assert np.linalg.norm(achieved - target) < 2e-3 * np.linalg.norm(target)
    assert np.all(np.abs(x[lay.nu2]) < 1e-9)  # no limit is active: ν₂ = 0


def test_slack_absorbs_an_infeasible_task(world):
    s = world.arms[0].read_state()
    ref = reference_at(s, (3.0, 0.0, 0.0))  # far out of reach and too fast
    pb, lay = qp(ControllerParams(), s, ref)
    x = qpsolvers.solve_problem(pb, solver="daqp").x
    dq = x[lay.dq]
    assert np.linalg.norm(x[lay.nu1]) > 1.0  # the slack takes what the joints cannot
    assert np.all(np.abs(dq) <= s.dq_max + 1e-9)
    assert np.max(np.abs(dq) / s.dq_max) > 0.99  # at least one joint at its velocity limit
    # the equality holds exactly with the slack: J θ̇ + ν = target
    np.testing.assert_allclose(pb.A @ x, pb.b, atol=1e-6)


def test_inequality_wins_over_the_equality_task(world):
    """A workspace bound above the wanted position: the heavy w₂ keeps ν₂ ≈ 0 and the
    position task gives way through ν₁."""
    s = world.arms[0].read_state()
    cp = replace(ControllerParams(), racket_z_min_m=float(s.p_racket[2] + 0.02))
    ref = reference_at(s, (0.0, 0.0, -0.05))
    pb, lay = qp(cp, s, ref)
    x = qpsolvers.solve_problem(pb, solver="daqp").x
    vz = s.J[2] @ x[lay.dq]
    bound = -cp.k2 * (s.p_racket[2] - cp.racket_z_min_m)  # the slowest rise the bound allows
    demanded = pb.b[2]  # what the position task asks for (downwards)
    conflict = bound - demanded
    # the two slacks share the conflict in inverse proportion to their weights
    nu2 = x[lay.nu2][-1]
    expected = conflict * cp.w1 / (cp.w1 + cp.w2)
    assert nu2 == pytest.approx(expected, rel=0.2)
    assert vz == pytest.approx(bound - nu2, abs=1e-6)
    assert x[lay.nu1][2] == pytest.approx(demanded - vz, abs=1e-6)  # ν₁ = b − J θ̇
    assert np.all(x[lay.nu2][:-1] < 1e-9)  # the other limits are not involved


def run_closed_loop(world, arm_i, ref_fn, params: ControllerParams, seconds: float):
    arm = world.arms[arm_i]
    ctrl = ArmController(params, 7, blade_radius=0.075)
    qs, dqs, errors, infos = [], [], [], []
    for k in range(int(seconds / world.dt)):
        s = arm.read_state()
        ref = ref_fn(k * world.dt, s)
        dq, info = ctrl.step(s, ref, world.arms[1 - arm_i].read_state())
        world.command(arm_i, dq)
        world.step()
        qs.append(arm.read_state().q)
        dqs.append(dq)
        errors.append(info.position_error)
        infos.append(info)
    return np.array(qs), np.array(dqs), np.array(errors), infos, ctrl


@pytest.mark.parametrize("limits", ["robot", "velocity"])
def test_qp_keeps_joints_inside_position_and_velocity_limits(world, limits):
    """Ask for poses far beyond the workspace in several directions: every joint stays inside
    its position limits and every command inside its velocity limit."""
    arm = world.arms[0]
    home = arm.read_state()
    cp = replace(ControllerParams(), racket_z_min_m=-5.0, separation_m=0.0, limits=limits)
    cases = [
        ([1.5, 0.5, 0.8], [0, -1, 0]),
        ([-0.5, 1.5, -0.5], [0, 0, -1]),
        ([0.3, 0.0, -1.5], [0, 0, -1]),
        ([-0.6, 0.6, 1.0], [1, 0, 0]),
    ]
    margins = []
    for offset, normal in cases:
        world.reset()

        goal = Reference(
            home.p_racket + np.array(offset, float),
            np.zeros(3),
            np.array(normal, float),
            np.zeros(3),
        )
        qs, dqs, _, _, ctrl = run_closed_loop(world, 0, lambda t, s, g=goal: g, cp, 3.0)
        assert ctrl.failures == 0
        assert np.all(qs >= arm.q_min), f"below a lower limit towards {offset}"
        assert np.all(qs <= arm.q_max), f"above an upper limit towards {offset}"
        assert np.all(np.abs(dqs) <= arm.dq_max + 1e-9)
        margins.append(np.minimum(qs - arm.q_min, arm.q_max - qs).min())
    # the margin b₂ is kept, up to the creep the weighted slack allows (and, with acceleration
    # limits, the overshoot of a joint that cannot stop at once) ...
    creep = 0.01 if limits == "velocity" else 0.03
    assert min(margins) > cp.joint_margin_rad - creep
    # ... and the test means something: a limit was reached
    assert min(margins) < cp.joint_margin_rad + 0.02


@pytest.mark.parametrize("limits", ["velocity", "robot"])
def test_racket_reaches_a_target_pose(world, limits):
    """A step of 11 cm and 13°: reached. With velocity limits only the error falls at every
    tick; under the arm's acceleration limits it may overshoot a little, as a real arm would
    that is given a step."""
    world.reset()
    arm = world.arms[0]
    start = arm.read_state()
    goal_p = start.p_racket + np.array([0.08, -0.05, 0.06])
    goal_n = np.array([0.2, -0.1, 1.0])
    goal_n /= np.linalg.norm(goal_n)
    cp = replace(ControllerParams(), limits=limits)
    _, _, errors, _, ctrl = run_closed_loop(
        world, 0, lambda t, s: Reference(goal_p, np.zeros(3), goal_n, np.zeros(3)), cp, 1.5
    )
    s = arm.read_state()
    assert np.linalg.norm(s.p_racket - goal_p) < 1e-3
    assert np.degrees(np.arccos(np.clip(s.normal @ goal_n, -1, 1))) < 0.5
    if limits == "velocity":
        decreasing = errors[1:] <= errors[:-1] + 1e-9
        assert decreasing[errors[:-1] > 1e-4].all()
    else:
        assert errors.max() < 1.1 * errors[0]  # never much farther than at the start
    assert ctrl.failures == 0


@pytest.mark.parametrize(
    ("name", "tolerance"),
    [("osqp", 1e-9), ("quadprog", 1e-9), ("proxqp", 1e-4)],  # proxqp stops at its own ε
)
def test_solvers_agree_with_daqp(world, name, tolerance):
    if name not in qpsolvers.available_solvers:
        pytest.skip(f"{name} is not installed")
    s = world.arms[0].read_state()
    reference = QPSolver("daqp")
    other = QPSolver(name)
    for offset in ((0.02, 0.0, 0.0), (0.0, 0.05, -0.03), (2.0, 0.0, 0.0)):
        pb, lay = qp(ControllerParams(), s, reference_at(s, offset))
        a = reference.solve(pb)
        b = other.solve(pb)
        assert a.found and b.found
        np.testing.assert_allclose(b.x[lay.dq], a.x[lay.dq], rtol=0, atol=tolerance)


def test_unknown_solver_names_what_to_install():
    with pytest.raises(SolverUnavailable, match="choose one of"):
        QPSolver("gurobi")


def test_failed_solve_holds_the_arm_and_is_counted(world):
    s = world.arms[0].read_state()
    ctrl = ArmController(ControllerParams(), 7, blade_radius=0.075)
    bad = Reference(np.array([np.nan, 0.0, 0.0]), np.zeros(3), s.normal, np.zeros(3))
    dq, info = ctrl.step(s, bad, None)
    assert not info.found and info.message
    assert np.all(dq == 0)
    assert ctrl.failures == 1
    # and the next good tick works again
    dq, info = ctrl.step(s, reference_at(s, (0.01, 0, 0)), None)
    assert info.found and np.linalg.norm(dq) > 0
