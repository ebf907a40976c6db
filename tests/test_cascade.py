"""Cascade juggling: two and three balls stay up, also when the world's α is not the model's."""

import pytest

from engine import presets
from engine.params import with_value
from engine.simulation import Simulation


def run(preset: str, seconds: float, seed: int, changes: dict | None = None) -> dict:
    params = presets.load(preset)
    for key, value in (changes or {}).items():
        params = with_value(params, key, value)
    sim = Simulation(params, seed=seed)
    sim.run(seconds)
    return sim.summary()


def assert_juggled(s: dict, balls: int) -> None:
    assert s["balls"] == balls
    assert s["drops"] == 0, s
    assert s["qp_failures"] == 0
    left, right = s["hits_per_arm"]
    assert min(left, right) >= 0.4 * s["hits"]  # both rackets take their share
    # every ball is hit: with N balls of flight time F the rackets hit about N/F times a second
    assert s["hits"] >= 0.8 * balls * s["sim_time_s"] / s["flight_time_s"]["median"]


@pytest.mark.parametrize("preset, balls", [("two_balls", 2), ("three_ball_cascade", 3)])
def test_balls_stay_up_for_40_seconds_with_default_noise(preset, balls):
    # (300 s runs of each are in the README; CI keeps this short)
    assert_juggled(run(preset, 40.0, seed=5), balls)


def test_three_balls_stay_up_with_the_worlds_alpha_ten_percent_below_the_models():
    """α_world 10 % below the model's: the balls leave the rackets slower than planned, fly
    shorter and land short; every hit re-aims from the estimate, and the rackets hit harder
    within their limits."""
    model_alpha = presets.load("three_ball_cascade").planner.alpha
    world = {"world.alpha": 0.9 * model_alpha}
    s = run("three_ball_cascade", 30.0, seed=6, changes=world)
    assert_juggled(s, 3)
    assert s["flight_time_s"]["median"] < s["flight_time_s"]["planned"] - 0.02
    for kind in ("velocity", "acceleration", "jerk"):
        assert s["limits"][kind]["over_fraction"] == 0.0, (kind, s["limits"])
    # learning α from the observer's impacts puts the flights and the throws back on plan
    learnt = run(
        "three_ball_cascade", 20.0, seed=6, changes=world | {"observer.alpha_learning_rate": 0.2}
    )
    assert learnt["drops"] == 0
    assert learnt["flight_time_s"]["median"] == pytest.approx(
        learnt["flight_time_s"]["planned"], abs=0.01
    )
    assert learnt["landing_error_mm"]["median"] < 0.6 * s["landing_error_mm"]["median"]
    assert learnt["alpha"]["measured"] == pytest.approx(0.9 * model_alpha, abs=0.02)


def test_hit_interval_follows_shannons_theorem():
    s = run("three_ball_cascade", 20.0, seed=5)
    # F·H = V·N with zero dwell: each racket hits every 2F/3
    assert s["hit_interval_s"]["median"] == pytest.approx(s["hit_interval_s"]["shannon"], rel=0.1)
