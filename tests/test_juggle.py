"""Whole-system behaviour, headless: DART world, camera, observer, planner and QPs together."""

import json

from engine import presets
from engine.params import with_value
from engine.simulation import Simulation
from tests.cli import juggle

TIMING_KEYS = {"wall_time_s", "real_time_factor", "tick_us", "control_us", "qp_us"}
DESIGN_KEYS = {
    "balls",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "hits",
    "hits_per_arm",
    "drops",
    "first_drop_s",
    "max_consecutive_hits",
    "tick_us",
    "qp_us",
    "qp_failures",
    "impact_error_mm",
    "hit_interval_s",
}


def run(preset: str, seconds: float, seed: int, **changes) -> dict:
    params = presets.load(preset)
    for key, value in changes.items():
        params = with_value(params, key.replace("__", "."), value)
    sim = Simulation(params, seed=seed)
    sim.run(seconds)
    return sim.summary()


def test_one_ball_stays_up_for_40_seconds_with_default_noise():
    s = run("one_ball", 40.0, seed=1)
    assert s["drops"] == 0, s
    assert s["qp_failures"] == 0
    left, right = s["hits_per_arm"]
    assert left >= 30 and right >= 30  # the rackets pass it back and forth
    assert s["impact_error_mm"]["p95"] < 15.0


def test_same_seed_same_result():
    a = run("one_ball", 6.0, seed=3)
    b = run("one_ball", 6.0, seed=3)
    c = run("one_ball", 6.0, seed=4)
    strip = lambda s: {k: v for k, v in s.items() if k not in TIMING_KEYS}  # noqa: E731
    assert strip(a) == strip(b)
    assert a["hits"] > 5
    assert strip(a) != strip(c)  # the seed really drives the noise


def test_cli_run_prints_one_json_object_with_the_design_keys():
    r = juggle(
        "run", "--preset", "one_ball", "--duration", "2", "--seed", "1", "--json",
        "--set", "controller.k1=35",
    )  # fmt: skip
    summary = json.loads(r.stdout)  # exactly one object, nothing else on stdout
    assert DESIGN_KEYS <= set(summary)
    assert summary["sim_time_s"] == 2.0 and summary["balls"] == 1
    assert set(summary["tick_us"]) == {"median", "p99"}
    assert len(summary["hits_per_arm"]) == 2
    assert "100%" in r.stderr  # the progress bar


def test_cli_run_refuses_a_bad_set_with_the_key():
    r = juggle(
        "run", "--preset", "one_ball", "--duration", "1", "--set", "vision.latency_s=-1",
        check=False,
    )  # fmt: skip
    assert r.returncode == 2
    assert "vision.latency_s" in r.stderr and r.stdout == ""


def test_osqp_drives_the_arms_as_well():
    daqp = run("one_ball", 4.0, seed=2)
    osqp = run("one_ball", 4.0, seed=2, controller__solver="osqp")
    assert osqp["qp_failures"] == 0
    assert osqp["hits"] == daqp["hits"] >= 5
    assert osqp["drops"] == 0
