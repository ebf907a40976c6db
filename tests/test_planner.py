"""The planner: hit plans from eqs. (1), (3), (4), the timed-sinusoid reference, and timing."""

import itertools

import numpy as np
import pytest

from engine import flight, impact, presets
from engine.observer import BallEstimate
from engine.params import PlannerParams, with_value
from engine.planner import Planner, move_time
from engine.simulation import Simulation

OFFSET = 0.023


def incoming(track, t_now, arrive_at, point, v_horizontal=(0.0, 0.8)):
    """A ball estimate that will descend through ``point`` at time ``arrive_at``."""
    T = arrive_at - t_now
    v_end = np.array([0.0, v_horizontal[1], -3.0])
    p_end = np.asarray(point, float)
    # run the parabola backwards from the arrival
    v0 = v_end - flight.GRAVITY * T
    p0 = p_end - v0 * T - 0.5 * flight.GRAVITY * T * T
    return BallEstimate(track, t_now, p0, v0, 0.002, True, None)


def test_hit_plan_sends_the_ball_to_the_other_racket():
    pp = PlannerParams()
    planner = Planner(pp, contact_offset=OFFSET, ball_count=1)
    est = incoming(0, 0.0, 0.4, pp.left[1].position)
    planner.update(0.0, [est], pp.alpha)
    plan = planner.arms[0].plan
    assert plan is not None and planner.arms[1].plan is None
    assert plan.t_hit == pytest.approx(0.4)
    np.testing.assert_allclose(plan.ball_hit, pp.left[1].position, atol=1e-9)
    # eq. (1): the planned throw lands on the right racket's point of the same lane
    landing, _ = flight.propagate(plan.ball_hit, plan.v_out, plan.flight_time)
    np.testing.assert_allclose(landing, pp.right[1].position, atol=1e-9)
    assert plan.flight_time == pytest.approx(pp.flight_time_s)
    # exact law: normal ∝ v_out − v_in, and eq. (3) with the planned racket speed gives v_out
    np.testing.assert_allclose(plan.normal, impact.normal_exact(plan.v_in, plan.v_out))
    out = impact.rebound(plan.v_in, plan.v_normal * plan.normal, plan.normal, pp.alpha)
    np.testing.assert_allclose(out, plan.v_out, atol=1e-9)
    np.testing.assert_allclose(plan.racket_hit, plan.ball_hit - OFFSET * plan.normal)


def test_eq4_law_is_selectable():
    pp = PlannerParams(normal_law="eq4")
    planner = Planner(pp, contact_offset=OFFSET, ball_count=1)
    planner.update(0.0, [incoming(0, 0.0, 0.4, pp.left[1].position, (0.0, 0.3))], pp.alpha)
    plan = planner.arms[0].plan
    np.testing.assert_allclose(plan.normal, impact.normal_eq4(plan.v_in, plan.v_out))
    # the normal component still follows eq. (3)
    out = impact.rebound(plan.v_in, plan.v_normal * plan.normal, plan.normal, pp.alpha)
    assert out @ plan.normal == pytest.approx(plan.v_out @ plan.normal)


def test_reference_is_a_smooth_timed_sinusoid_through_the_impact():
    pp = PlannerParams()
    planner = Planner(pp, contact_offset=OFFSET, ball_count=1)
    est = incoming(0, 0.0, 0.5, pp.left[0].position)
    arm = planner.arms[0]
    arm.start(0.0, *arm.rest_pose())
    planner.update(0.0, [est], pp.alpha)
    plan = arm.plan
    dt = 1e-4
    ts = np.arange(0.0, plan.t_hit + pp.swing_time_s / 2 - dt, dt)
    refs = [arm.reference(t) for t in ts]
    P = np.array([r.p for r in refs])
    V = np.array([r.v for r in refs])
    # continuous position, and the feed-forward velocity is its derivative
    np.testing.assert_allclose(np.diff(P, axis=0) / dt, 0.5 * (V[1:] + V[:-1]), atol=2e-3)
    assert np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)) < 2.0 * dt * 2.5
    # at the planned time: at the planned point, moving along the normal at the planned speed
    at = arm.reference(plan.t_hit)
    np.testing.assert_allclose(at.p, plan.racket_hit, atol=1e-9)
    np.testing.assert_allclose(at.v, plan.v_normal * plan.normal, atol=1e-9)
    np.testing.assert_allclose(at.n, plan.normal, atol=1e-9)


def test_two_balls_due_together_get_one_racket_hit_not_two():
    pp = PlannerParams()
    planner = Planner(pp, contact_offset=OFFSET, ball_count=2)
    a = incoming(0, 0.0, 0.40, pp.left[0].position)
    b = incoming(1, 0.0, 0.45, pp.left[2].position)
    planner.update(0.0, [a, b], pp.alpha)
    arm = planner.arms[0]
    assert arm.plan.track == 0
    # after the first hit, the second ball is too close to reach: it is not planned
    for t in np.arange(0.0, 0.47, 0.005):
        planner.update(float(t), [a, b] if t < 0.40 else [b], pp.alpha)
        if arm.plan is not None and t > 0.40 + pp.swing_time_s / 2:
            assert arm.plan.track != 1
    assert [p.track for p in arm.history] == [0]


def test_throw_timing_leaves_room_at_the_other_racket():
    """A ball already due at the right racket when this one would arrive: the left racket
    changes the flight time (the apex) so the right one can take both."""
    pp = PlannerParams(flight_time_adjust_s=0.1)
    planner = Planner(pp, contact_offset=OFFSET, ball_count=2)
    t_hit = 0.3
    busy = t_hit + pp.flight_time_s + 0.02  # would arrive 20 ms after the thrown ball
    a = incoming(0, 0.0, t_hit, pp.left[1].position)
    # from the far side of the right racket, so its path keeps clear of this throw's
    b = incoming(1, 0.0, busy, pp.right[1].position, (0.0, 0.8))
    planner.update(0.0, [a, b], pp.alpha)
    plan = planner.arms[0].plan
    need = move_time(pp, np.array(pp.right[1].position), np.array(pp.right[1].position))
    assert abs(plan.t_hit + plan.flight_time - busy) >= need
    assert abs(plan.flight_time - pp.flight_time_s) <= pp.flight_time_adjust_s + 1e-9


def test_no_racket_is_given_two_hits_closer_than_it_can_move_between():
    params = presets.load("three_ball_cascade")
    sim = Simulation(params, seed=7)
    sim.run(25.0)
    pp = params.planner
    # three balls at F = 1 s: about three hits a second once all are up
    assert sim.metrics.hits > 60
    for arm in sim.planner.arms:
        plans = arm.history
        assert len(plans) > 25
        for p1, p2 in itertools.pairwise(plans):
            need = move_time(pp, p1.ball_hit, p2.ball_hit, limit=True)
            assert p2.t_hit - p1.t_hit >= need - 1e-9


def test_both_laws_and_the_flight_time_are_tunable_live():
    sim = Simulation(presets.load("one_ball"), seed=1)
    sim.run(1.0)
    p = with_value(sim.params, "planner.normal_law", "eq4")
    p = with_value(p, "planner.flight_time_s", 0.7)
    assert sim.apply(p) == []  # no reset needed
    assert sim.planner.params.normal_law == "eq4"
    sim.run(3.0)
    flights = {round(x.flight_time, 3) for x in list(sim.planner.arms[0].history)[-2:]}
    assert flights == {0.7}
