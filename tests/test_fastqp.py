"""The compiled hot path (engine.fastqp) builds the same QP as the readable one: the tasks,
limits and command bounds of engine.tasks / engine.limits, stacked by engine.qp.build_qp and
laid out for DAQP by engine.solver.daqp_form; and it steers the arm the same way."""

from dataclasses import replace

import numpy as np
import pytest

from engine.controller import ArmController
from engine.fastqp import FastQP
from engine.kinematics import Reference
from engine.limits import BladeHeight, CommandHistory, JointLimits, Separation, command_bounds
from engine.params import ControllerParams, Params
from engine.qp import build_qp
from engine.solver import daqp_form
from engine.tasks import NormalTask, PositionTask
from engine.world import World


@pytest.fixture(scope="module")
def world():
    return World(Params())


def readable(state, ref, other, params, last):
    tasks = [PositionTask(), NormalTask()]
    for t in tasks:
        t.set_target(ref)
    bounds, fallback = command_bounds(state, last, params)
    limits = [JointLimits(state.q.size), Separation(0.075), BladeHeight()]
    built = build_qp(tasks, limits, state, other, params, bounds)
    return (built.problem.P, built.problem.q, *daqp_form(built.problem)), fallback


@pytest.mark.parametrize("limits", ["robot", "velocity"])
@pytest.mark.parametrize("with_other", [True, False])
def test_the_compiled_kernel_builds_the_readable_qp(world, limits, with_other):
    rng = np.random.default_rng(3)
    params = replace(ControllerParams(), limits=limits)
    arm, other_arm = world.arms
    fast = FastQP(7)
    for k in range(12):
        q = arm.q_min + (arm.q_max - arm.q_min) * rng.uniform(0.02, 0.98, 7)
        arm.set_positions(q)
        s = arm.read_state()
        other = other_arm.read_state() if with_other else None
        n = rng.normal(size=3)
        ref = Reference(
            s.p_racket + rng.normal(scale=0.05, size=3),
            rng.normal(scale=0.5, size=3),
            n / np.linalg.norm(n) if k % 3 else s.normal.copy(),
            rng.normal(scale=1.0, size=3),
        )
        last = CommandHistory(rng.uniform(-2, 2, 7), rng.uniform(-10, 10, 7), 0.001)
        want, fallback = readable(s, ref, other, params, last)
        got, manipulability = fast.build(s, ref, other, params, last, 0.075)
        assert manipulability > 0.0
        for name, a, b in zip(("H", "f", "C", "upper", "lower", "sense"), got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=name)
        np.testing.assert_array_equal(fast.fallback, fallback)
    arm.set_positions(arm.home)


def test_the_compiled_path_steers_the_arm_as_the_readable_one(world):
    """Closed loop, one arm: the compiled path (DAQP) and the readable one (the same QP
    through DAQP via the generic path) give the same commands."""
    world.reset()
    arm = world.arms[0]
    start = arm.read_state()
    goal = Reference(
        start.p_racket + np.array([0.06, -0.04, 0.05]), np.zeros(3), start.normal, np.zeros(3)
    )
    fast = ArmController(ControllerParams(), 7, blade_radius=0.075)
    slow = ArmController(ControllerParams(), 7, blade_radius=0.075)
    worst = 0.0
    for _ in range(300):
        s = arm.read_state()
        other = world.arms[1].read_state()
        dq_fast, _ = fast.step(s, goal, other)
        # the readable path: the same controller's logic without the compiled branch
        slow_dq = _readable_step(slow, s, goal, other)
        worst = max(worst, float(np.max(np.abs(dq_fast - slow_dq))))
        world.command(0, dq_fast)
        world.step()
    assert worst < 1e-8


def _readable_step(ctrl, state, ref, other):
    for task in ctrl.tasks:
        task.set_target(ref)
    bounds, _ = command_bounds(state, ctrl.history, ctrl.params)
    qp = ctrl.builder.build(ctrl.tasks, ctrl.limits, state, other, ctrl.params, bounds)
    res = ctrl.solver.solve(qp.problem)
    dq = np.clip(res.x[: ctrl.n], bounds.lower, bounds.upper)
    ctrl.history = CommandHistory(dq, (dq - ctrl.history.u) / ctrl.dt, ctrl.dt)
    return dq


@pytest.mark.parametrize("solver", ["daqp", "quadprog"])
def test_a_reference_with_a_nan_brakes_instead_of_solving(world, solver):
    """Both paths refuse a problem with non-finite numbers: no solve, a failure with its
    reason, and the arm brakes within this tick's bounds."""
    world.reset()
    arm = world.arms[0]
    s = arm.read_state()
    ctrl = ArmController(ControllerParams(solver=solver), 7, blade_radius=0.075)
    ctrl.history = CommandHistory(np.full(7, 0.5), np.zeros(7), 0.001)
    bad = Reference(np.array([np.nan, 0.0, 0.5]), np.zeros(3), s.normal, np.zeros(3))
    dq, info = ctrl.step(s, bad, world.arms[1].read_state())
    assert not info.found
    assert info.message == "QP has non-finite data"
    assert ctrl.failures == 1
    bounds, _ = command_bounds(s, CommandHistory(np.full(7, 0.5), np.zeros(7), 0.001), ctrl.params)
    assert np.all(dq >= bounds.lower - 1e-12) and np.all(dq <= bounds.upper + 1e-12)
    assert np.all(np.abs(dq) < 0.5)  # towards rest
    good = Reference(s.p_racket, np.zeros(3), s.normal, np.zeros(3))
    _, info = ctrl.step(arm.read_state(), good, world.arms[1].read_state())
    assert info.found  # the next sound problem is solved again


def test_the_compiled_finish_is_the_readable_conclusion_bit_for_bit(world):
    """fastqp.finish (the daqp path's end of a step) gives exactly what
    ArmController._conclude gives for the same solution: the clipped command, the history's
    acceleration, ‖ν₁‖, ‖ν₂‖ and the position error."""
    from engine.fastqp import finish
    from engine.limits import Bounds

    rng = np.random.default_rng(11)
    s = world.arms[0].read_state()
    ctrl = ArmController(ControllerParams(), 7, blade_radius=0.075)
    for _ in range(200):
        x = rng.normal(scale=2.0, size=28)
        lower = rng.uniform(-2.0, 0.0, 28)
        upper = lower + rng.uniform(0.0, 2.0, 28)
        u = rng.uniform(-2, 2, 7)
        ref_p = s.p_racket + rng.normal(scale=0.05, size=3)
        ctrl.history = CommandHistory(u.copy(), np.zeros(7), 0.001)
        want, info = ctrl._conclude(
            s, Bounds(lower[:7], upper[:7]), (x[:7], x[7:12], x[12:]), 0.0, "", 0.0, 0.0, 0
        )
        dq, a = np.empty(7), np.empty(7)
        nu1, nu2, err = finish(x, lower, upper, u, 0.001, s.p_racket, ref_p, dq, a)
        e = s.p_racket - ref_p
        assert np.array_equal(dq, want)
        assert np.array_equal(a, ctrl.history.a)
        assert (nu1, nu2) == (info.nu1_norm, info.nu2_norm)
        assert err == np.sqrt(e @ e)


def test_the_kept_daqp_workspace_solves_as_daqp_solve_does_bit_for_bit(world):
    """solve_daqp_form keeps a DAQP workspace per problem size and refactors H only when the
    weights change: each solution is daqp.solve's for the same problem, bit for bit, through
    changes of state, of weights and of problem size (with and without the other arm)."""
    import daqp

    from engine.solver import QPSolver

    rng = np.random.default_rng(5)
    arm, other_arm = world.arms
    fast, solver = FastQP(7), QPSolver("daqp")
    base = ControllerParams()
    heavier = replace(base, w1=base.w1 * 3.0, w2=base.w2 * 0.5)
    for k in range(60):
        params = base if (k // 20) % 2 == 0 else heavier
        q = arm.q_min + (arm.q_max - arm.q_min) * rng.uniform(0.05, 0.95, 7)
        arm.set_positions(q)
        s = arm.read_state()
        other = other_arm.read_state() if k % 7 else None
        ref = Reference(
            s.p_racket + rng.normal(scale=0.03, size=3), np.zeros(3), s.normal, np.zeros(3)
        )
        last = CommandHistory(rng.uniform(-1, 1, 7), rng.uniform(-5, 5, 7), 0.001)
        problem, _ = fast.build(s, ref, other, params, last, 0.075)
        want = daqp.solve(*(a.copy() for a in problem))[0]
        got = solver.solve_daqp_form(*problem, same_H=fast.same_H)
        assert got.found
        assert np.array_equal(got.x, want)
    assert len(solver._daqp) == 2  # one workspace per size
