"""The simulation's own bookkeeping: the launcher, drops and relaunches, air drag, the
summary's numbers and the frozen snapshot the dashboard draws."""

import numpy as np
import pytest

from engine import presets
from engine.flight import G
from engine.metrics import Metrics
from engine.params import MetricsParams, Params, with_value
from engine.pattern import Pattern
from engine.planner import HitPlan
from engine.simulation import Simulation
from engine.world import MAX_BALLS


def test_the_launcher_drops_each_ball_over_the_waiting_racket_at_the_patterns_times():
    params = presets.load("three_ball_cascade")
    sim = Simulation(params, seed=1)
    launcher = sim.launcher
    pattern = Pattern.from_params(params.planner)
    F, n = pattern.flight_time, 3
    pending = sorted(launcher.pending.values(), key=lambda x: x.ball)
    assert [p.ball for p in pending] == [0, 1, 2]
    t_first = max(params.balls.first_arrival_s, np.sqrt(2 * params.balls.launch_height_m / G))
    for launch in pending:
        tau = 2 * F * launch.ball / n  # Shannon: ball k reaches the left racket at 2F·k/N
        side = 0 if tau < F - 1e-9 else 1
        assert launch.side == side
        assert launch.t_arrival == pytest.approx(t_first + (tau if side == 0 else tau - F))
        waiting = pattern.rest_point(side)[0]  # where the racket waits: no move for it
        above = waiting + np.array([0.0, 0.0, params.balls.launch_height_m])
        np.testing.assert_allclose(launch.position, above)
    sim.run(t_first + F)
    assert sim.launcher.launches == 3 and not sim.launcher.pending
    assert sim.world.active[:3].all() and not sim.world.active[3:].any()


def test_a_dropped_ball_is_counted_and_comes_back():
    sim = Simulation(presets.load("two_balls"), seed=1)
    sim.run(3.0)
    hits = sim.metrics.hits
    assert hits > 5 and sim.metrics.drops == 0
    sim.drop_all()
    assert not sim.world.active.any()
    delay = sim.params.balls.relaunch_delay_s
    sim.run(delay + 2.0)
    assert sim.world.active[:2].all()  # relaunched by themselves
    assert sim.metrics.hits > hits  # and juggled again
    summary = sim.summary()
    assert summary["launches"] == 4


def test_launch_ball_fills_a_free_place_only():
    params = with_value(presets.load("two_balls"), "balls.count", 2)
    sim = Simulation(params, seed=1)
    assert not sim.launch_ball()  # both balls are already on their way
    sim.run(2.5)
    sim.world.park_ball(1)  # as if it had left without being counted
    assert sim.launch_ball()
    assert 1 in sim.launcher.pending
    assert not sim.launch_ball()


def test_air_drag_slows_a_ball_in_the_world():
    fast = np.array([0.0, 0.0, 6.0])

    def apex(drag):
        sim = Simulation(with_value(Params(), "world.drag_coefficient", drag), seed=0)
        sim.world.place_ball(0, np.array([0.5, 0.0, 1.0]), fast)
        top = 0.0
        for _ in range(800):
            sim.world.step()
            top = max(top, sim.world.ball_position(0)[2])
        return top

    no_drag, drag = apex(0.0), apex(0.47)
    assert no_drag == pytest.approx(1.0 + 6.0**2 / (2 * 9.81), abs=0.01)
    assert drag < no_drag - 0.05  # C_d 0.47 on a 2.7 g ball: tens of centimetres at 6 m/s


def plan(arm, track, t, ball_hit, target, flight_time=0.6):
    z = np.zeros(3)
    return HitPlan(
        arm, track, t, np.array(ball_hit), z, z, z, 0.0, z, np.array(target), 0, flight_time
    )


class FakePlanner:
    def __init__(self):
        self.plans = {}

    def plan_at(self, arm, t, window):
        p = self.plans.get(arm)
        return p if p is not None and abs(p.t_hit - t) < window else None


def test_metrics_summary_counts_errors_intervals_and_flights():
    m = Metrics(MetricsParams())
    planner = FakePlanner()
    # ball 0: left at 1.0 (aimed at the right's point), right at 1.6, left at 2.2
    planner.plans[0] = plan(0, 0, 1.0, [0.5, 0.25, 0.45], [0.5, -0.25, 0.45])
    m.racket_contacts(1.0, [(0, 0, np.array([0.5, 0.25, 0.452]))], planner)
    m.racket_contacts(1.001, [(0, 0, np.array([0.5, 0.25, 0.452]))], planner)  # same hit
    planner.plans[1] = plan(1, 0, 1.6, [0.5, -0.25, 0.45], [0.5, 0.25, 0.45])
    m.racket_contacts(1.6, [(0, 1, np.array([0.53, -0.21, 0.45]))], planner)
    planner.plans[0] = plan(0, 0, 2.2, [0.5, 0.25, 0.45], [0.5, -0.25, 0.45])
    m.racket_contacts(2.2, [(0, 0, np.array([0.5, 0.25, 0.45]))], planner)
    m.drop(3.0, 0)
    s = m.summary(balls=1, sim_time=4.0, wall_time=2.0)
    assert s["hits"] == 3 and s["hits_per_arm"] == [2, 1]
    assert s["drops"] == 1 and s["first_drop_s"] == 3.0 and s["max_consecutive_hits"] == 3
    assert s["real_time_factor"] == 2.0
    assert s["impact_error_mm"]["median"] == pytest.approx(2.0)  # 2, 50, 0 mm
    assert s["landing_error_mm"]["median"] == pytest.approx(25.0)  # 50 mm, then 0 mm
    assert s["hit_interval_s"]["median"] == pytest.approx(1.2)  # the left racket's
    assert s["flight_time_s"]["median"] == pytest.approx(0.6)
    assert s["hit_interval_s"]["shannon"] == pytest.approx(1.2)  # 2F/N with N = 1
    assert m.consecutive == 0


def test_metrics_memory_is_bounded_however_long_the_run():
    m = Metrics(MetricsParams())
    for k in range(250_000):
        m.tick(1000 + 100 * (k % 7), 500)  # 1.0 … 1.6 µs, median 1.3
    assert m.ticks == 250_000 and len(m.tick_ns) == m.tick_ns.capacity
    assert m.summary(balls=1, sim_time=1, wall_time=1)["tick_us"]["median"] == 1.3
    assert len(m.recent_drops) == 0
    for k in range(1000):
        m.drop(float(k), 0)
    assert m.drops == 1000 and len(m.recent_drops) < 1000


def test_the_snapshot_is_a_frozen_copy_of_the_world():
    sim = Simulation(presets.load("one_ball"), seed=1)
    sim.run(1.0)
    snap = sim.snapshot()
    assert snap.t == pytest.approx(1.0)
    assert snap.body_transforms.shape == (len(sim.world.bodies), 4, 4)
    assert snap.ball_positions.shape == (MAX_BALLS, 3) and snap.ball_active.sum() == 1
    np.testing.assert_allclose(snap.ball_positions[0], sim.world.ball_position(0))
    assert len(snap.arms) == 2 and snap.shapes
    assert snap.paths and all(p.duration > 0 for p in snap.paths)
    with pytest.raises(ValueError):
        snap.body_transforms[0, 0, 0] = 5.0  # read-only
    before = snap.ball_positions.copy()
    sim.run(0.2)
    np.testing.assert_array_equal(snap.ball_positions, before)  # the engine moved on, not it
    plans = [a.plan for a in snap.arms if a.plan is not None]
    for p in plans:
        assert not p.ball_hit.flags.writeable


def test_five_balls_beyond_the_arms_drop_balls_but_never_break_a_limit():
    """Five balls ask a Panda for more racket acceleration between hits than it has (see the
    README's measurements): balls are dropped and relaunched, and through all of it no joint
    goes past its velocity, acceleration or jerk limit."""
    sim = Simulation(presets.load("five_balls"), seed=3)
    sim.run(12.0)
    s = sim.summary()
    assert s["balls"] == 5 and s["launches"] >= 5
    assert min(s["hits_per_arm"]) > 10
    for kind in ("velocity", "acceleration", "jerk"):
        assert s["limits"][kind]["over_fraction"] == 0.0, (kind, s["limits"])
        assert s["limits"][kind]["peak_ratio"] <= 1.0 + 1e-6, (kind, s["limits"])
