"""The arm's limits: each bound against its formula, and commanded sequences that never break
a limit of the real arm, wherever the controller is sent (near a position limit, at the
velocity limit, with impossible steps); the torque-driven world within its effort limits."""

from dataclasses import replace

import numpy as np
import pytest

from engine import presets
from engine.controller import ArmController
from engine.kinematics import Reference
from engine.limits import (
    AccelerationLimit,
    Bounds,
    CommandHistory,
    JerkLimit,
    PositionBraking,
    VelocityLimit,
    command_bounds,
)
from engine.metrics import LimitUsage
from engine.params import ControllerParams, Params, with_value
from engine.simulation import Simulation
from engine.world import World

DT = 0.001
CP = ControllerParams()


@pytest.fixture(scope="module")
def world():
    return World(Params())


def test_each_bound_is_its_formula(world):
    s = world.arms[0].read_state()
    rng = np.random.default_rng(0)
    last = CommandHistory(rng.uniform(-1, 1, 7), rng.uniform(-5, 5, 7), DT)
    v = VelocityLimit().bounds(s, CP)
    np.testing.assert_allclose(v.upper, CP.velocity_scale * s.dq_max)
    np.testing.assert_allclose(v.lower, -CP.velocity_scale * s.dq_max)
    b = PositionBraking().bounds(s, CP)
    a_b = CP.braking * s.ddq_max
    np.testing.assert_allclose(b.upper, np.sqrt(2 * a_b * (s.q_max - s.q)))
    np.testing.assert_allclose(b.lower, -np.sqrt(2 * a_b * (s.q - s.q_min)))
    env = Bounds(np.maximum(v.lower, b.lower), np.minimum(v.upper, b.upper))
    acc = AccelerationLimit().bounds(s, last, env)
    rate = s.dddq_max / s.ddq_max
    hi = np.minimum(s.ddq_max, rate * (env.upper - last.u))
    lo = np.maximum(-s.ddq_max, rate * (env.lower - last.u))
    np.testing.assert_allclose(acc.upper, last.u + hi * DT)
    np.testing.assert_allclose(acc.lower, last.u + lo * DT)
    jerk = JerkLimit().bounds(s, last)
    np.testing.assert_allclose(jerk.upper, last.u + (last.a + s.dddq_max * DT) * DT)
    np.testing.assert_allclose(jerk.lower, last.u + (last.a - s.dddq_max * DT) * DT)
    both, fallback = command_bounds(s, last, CP)
    assert not fallback.any()
    np.testing.assert_allclose(both.upper, np.minimum(acc.upper, jerk.upper))
    np.testing.assert_allclose(both.lower, np.maximum(acc.lower, jerk.lower))
    only_v, _ = command_bounds(s, last, replace(CP, limits="velocity"))
    np.testing.assert_allclose(only_v.upper, v.upper)


def test_a_joint_past_its_braking_curve_brakes_as_hard_as_the_limits_allow(world):
    arm = world.arms[0]
    q = arm.home.copy()
    q[1] = arm.q_max[1] - 0.01  # 1 cm of rad from the limit ...
    arm.set_positions(q)
    s = arm.read_state()
    last = CommandHistory.at_rest(7, DT)
    last.u[1] = 2.0  # ... and rushing at it
    bounds, fallback = command_bounds(s, last, CP)
    assert fallback[1] and not fallback[[0, 2, 3, 4, 5, 6]].any()
    # the hardest braking within the acceleration and jerk limits
    box_lo = max(last.u[1] + (last.a[1] - s.dddq_max[1] * DT) * DT, last.u[1] - s.ddq_max[1] * DT)
    assert bounds.lower[1] == bounds.upper[1] == pytest.approx(box_lo)
    arm.set_positions(arm.home)


def usage_of(commands: np.ndarray, state) -> LimitUsage:
    u = LimitUsage(DT)
    for dq in commands:
        u.motion(0, dq, state.dq_max, state.ddq_max, state.dddq_max)
        u.end_tick()
    return u


def drive(world, refs, seconds, params=CP):
    """Closed loop of the left arm on a reference function; the commands and positions."""
    world.reset()
    arm = world.arms[0]
    ctrl = ArmController(params, 7, blade_radius=0.075, dt=DT)
    cmds, qs, fallbacks = [], [], 0
    for k in range(int(seconds / DT)):
        s = arm.read_state()
        dq, info = ctrl.step(s, refs(k * DT, s), world.arms[1].read_state())
        fallbacks += info.fallbacks
        world.command(0, dq)
        world.step()
        cmds.append(dq)
        qs.append(arm.read_state().q)
    return np.array(cmds), np.array(qs), fallbacks


@pytest.mark.parametrize(
    "case", ["steps beyond reach", "fast sinusoid", "towards a position limit"]
)
def test_no_commanded_sequence_breaks_a_limit(world, case):
    arm = world.arms[0]
    home = arm.read_state()
    if case == "steps beyond reach":
        goals = [np.array(g) for g in ([0.6, 0.4, 0.5], [-0.5, 0.2, -0.4], [0.3, -0.6, 0.8])]

        def refs(t, s):
            g = goals[int(t / 0.7) % len(goals)]
            return Reference(home.p_racket + g, np.zeros(3), home.normal, np.zeros(3))

    elif case == "fast sinusoid":  # 6 Hz, 10 cm: asks for ~140 m/s², far past the arm

        def refs(t, s):
            w = 2 * np.pi * 6
            off = 0.1 * np.array([np.sin(w * t), 0.0, np.cos(w * t)])
            vel = 0.1 * w * np.array([np.cos(w * t), 0.0, -np.sin(w * t)])
            return Reference(home.p_racket + off, vel, home.normal, np.zeros(3))

    else:  # racket far down and behind: joint 2 and 4 run into their limits

        def refs(t, s):
            goal = home.p_racket + np.array([-0.8, 0.3, -0.9])
            return Reference(goal, np.zeros(3), np.array([0.0, 0.0, -1.0]), np.zeros(3))

    params = replace(CP, racket_z_min_m=-5.0, separation_m=0.0, joint_margin_rad=0.0)
    cmds, qs, _ = drive(world, refs, 2.1, params)
    usage = usage_of(cmds, home).summary()
    for kind in ("velocity", "acceleration", "jerk"):
        assert usage[kind]["over_fraction"] == 0.0, (kind, usage[kind])
        assert usage[kind]["peak_ratio"] <= 1.0 + 1e-6
    assert usage["acceleration"]["peak_ratio"] > 0.99  # the limits were reached: it means something
    assert np.all(qs >= arm.q_min - 1e-9) and np.all(qs <= arm.q_max + 1e-9)
    if case == "towards a position limit":
        margin = np.minimum(qs - arm.q_min, arm.q_max - qs).min()
        assert margin < 0.05  # it got there, and stopped in time


def test_velocity_only_is_what_the_arm_used_to_do():
    """The switch: with velocity limits only, the commands break the acceleration limits (as
    the report's kinematic QP does; far less often now that the references are smooth);
    with the robot's, never."""
    base = presets.load("one_ball")
    out = {}
    for mode in ("velocity", "robot"):
        sim = Simulation(with_value(base, "controller.limits", mode), seed=1)
        sim.run(3.0)
        out[mode] = sim.summary()["limits"]
    assert out["velocity"]["acceleration"]["over_fraction"] > 0.0
    assert out["velocity"]["acceleration"]["peak_ratio"] > 1.0
    for kind in ("velocity", "acceleration", "jerk"):
        assert out["robot"][kind]["over_fraction"] == 0.0
    assert out["robot"]["effort"] is None  # no torques in a velocity-driven world


def test_the_torque_driven_world_juggles_within_its_effort_limits():
    params = with_value(presets.load("one_ball"), "world.actuation", "torque")
    sim = Simulation(params, seed=1)
    sim.run(4.0)
    s = sim.summary()
    assert s["drops"] == 0 and s["hits"] >= 4
    assert s["limits"]["effort"]["over_fraction"] == 0.0
    assert 0.05 < s["limits"]["effort"]["peak_ratio"] <= 1.0
    for kind in ("velocity", "acceleration", "jerk"):
        assert s["limits"][kind]["over_fraction"] == 0.0
    assert s["limits_measured"]["velocity"]["over_fraction"] == 0.0
    # the torque loop follows the commands: the joints move as they were told
    arm = sim.world.arms[0]
    commanded = sim.controllers[0].history.u
    measured = arm.skeleton.getVelocities()[arm.dofs]
    assert np.max(np.abs(commanded - measured)) < 0.05
