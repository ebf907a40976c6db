"""Conditions and one run as a pure function (engine.evaluate): no Ray here."""

from __future__ import annotations

import json

import numpy as np
import pytest

from engine import evaluate, presets
from engine.evaluate import ConditionError
from engine.launcher import Launcher
from engine.params import ParamError, Params, loads, to_json, with_value
from engine.simulation import Simulation


def test_a_condition_draws_from_its_seed_alone():
    p = Params()
    alpha_off = evaluate.resolve("alpha_off", p)
    draws = [alpha_off.draw(p, seed)[0][1] for seed in range(20)]
    assert draws == [alpha_off.draw(p, seed)[0][1] for seed in range(20)]  # the same again
    assert len(set(draws)) == 20
    model = p.planner.alpha
    assert all(0.9 * model <= a <= 1.1 * model for a in draws)
    # composing conditions draws the same α for the same seed; noisy's values are fixed
    both = dict(evaluate.resolve("noisy+alpha_off", p).draw(p, 7))
    assert both["world.alpha"] == alpha_off.draw(p, 7)[0][1]
    assert (both["vision.noise_m"], both["vision.latency_s"], both["vision.dropout"]) == (
        0.003,
        0.02,
        0.05,
    )
    assert evaluate.resolve("nominal", p).draw(p, 3) == []


def test_a_condition_is_defined_on_the_command_line_or_in_the_preset():
    windy = evaluate.resolve("windy:world.drag_coefficient=0.2:0.4,observer.impact=reinit")
    values = dict(windy.draw(Params(), 5))
    assert 0.2 <= values["world.drag_coefficient"] <= 0.4
    assert values["observer.impact"] == "reinit"
    assert evaluate.resolve(windy.spec()).draw(Params(), 5) == windy.draw(Params(), 5)
    p = with_value(
        Params(), "meta.conditions", "gusty:world.drag_coefficient=0.5;late:vision.latency_s=*2:3"
    )
    late = dict(evaluate.resolve("gusty+late", p).draw(p, 1))
    assert late["world.drag_coefficient"] == 0.5
    assert 0.02 <= late["vision.latency_s"] <= 0.03  # a factor of the preset's 10 ms


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("gusty", ["no condition named 'gusty'", "noisy"]),
        ("x:world.no_such_key=1:2", ["no_such_key"]),
        ("x:world.alpha=0.9:0.2", ["above hi"]),
        ("x:observer.impact=sideways", ["observer.impact"]),
        ("x:world.alpha", ["expected key=value"]),
    ],
)
def test_a_bad_condition_is_refused_with_what_is_wrong(text, words):
    with pytest.raises(ParamError) as e:
        evaluate.resolve(text, Params())
    assert isinstance(e.value, ConditionError) or "observer.impact" in str(e.value)
    for w in words:
        assert w in str(e.value)


def test_the_launch_spread_moves_each_release_point_within_its_disc():
    p = presets.load("three_ball_cascade")
    rng = np.random.default_rng(3)
    plain = Launcher(p, rng)
    plain.reset()
    state = rng.bit_generator.state
    straight = {b: launch.position.copy() for b, launch in plain.pending.items()}
    assert rng.bit_generator.state == state  # spread 0 draws nothing: today's numbers stay
    spread = with_value(p, "balls.launch_spread_m", 0.03)
    moved = Launcher(spread, np.random.default_rng(3))
    moved.reset()
    offsets = [moved.pending[b].position - straight[b] for b in straight]
    horizontal = [float(np.hypot(*d[:2])) for d in offsets]
    assert all(0.0 < h <= 0.03 for h in horizontal)
    assert all(d[2] == 0.0 for d in offsets)
    assert len(set(horizontal)) == len(horizontal)


def test_a_run_in_chunks_has_the_numbers_of_one_run():
    p = presets.load("two_balls")
    cond = evaluate.resolve("x:balls.launch_spread_m=0.02:0.03,world.alpha=*0.9:0.95")
    chunks = list(evaluate.run_chunks(p, 2, cond, 1.5, chunk_s=0.5))
    assert [round(c["sim_time_s"], 3) for c in chunks] == [0.5, 1.0, 1.5]
    sim = Simulation(evaluate.apply(p, cond.draw(p, 2)), seed=2)
    sim.run(1.5)
    whole = sim.summary()
    last = chunks[-1]
    for key in ("hits", "drops", "max_consecutive_hits", "landing_error_mm", "impact_error_mm"):
        assert last[key] == whole[key], key
    assert last["set"] == evaluate.assignments(cond.draw(p, 2))
    # the tree as JSON gives the same run (what a worker gets)
    again = evaluate.run(evaluate.tree_text(p), 2, cond, 1.5)
    assert again["hits"] == last["hits"] and again["impact_error_mm"] == last["impact_error_mm"]


def _row(hits, drops, landing=10.0, acc=0.9):
    return {
        "seed": 0,
        "condition": "nominal",
        "hits": hits,
        "drops": drops,
        "max_consecutive_hits": hits - 3 * drops,
        "landing_error_mm": {"median": landing, "p95": landing},
        "limits": {"acceleration": {"over_fraction": 0.0, "peak_ratio": acc}, "effort": None},
        "sim_time_s": 10.0,
        "wall_time_s": 12.0,
    }


def test_the_objectives_and_the_overall_numbers():
    rows = [_row(30, 0), _row(24, 2, landing=30.0, acc=1.0), _row(28, 0)]
    assert evaluate.objective("success_rate").value(rows) == pytest.approx(2 / 3)
    assert evaluate.objective("hits").value(rows) == pytest.approx(82 / 3)
    assert evaluate.objective("landing_error_mm").value(rows) == pytest.approx(50 / 3)
    assert evaluate.objective("peak_acceleration").value(rows) == 1.0
    overall = evaluate.aggregate(rows, wall_time_s=18.0)
    assert overall["success_rate"] == pytest.approx(0.6667)
    assert overall["hits"]["median"] == 28.0
    assert overall["wall_over_runs_wall"] == 0.5
    assert overall["throughput"]["sim_s_per_wall_s"] == pytest.approx(30 / 18, abs=1e-3)
    with pytest.raises(ParamError, match="no objective"):
        evaluate.objective("fun")


def test_the_meta_section_is_part_of_a_preset():
    data = json.loads(to_json(presets.load("one_ball")))
    data["meta"] = {
        "study": "demo",
        "trial": 4,
        "objectives": [55.0, 1.0],
        "objective_names": ["hits", "success_rate"],
        "date": "2026-01-01T00:00:00+00:00",
    }
    p = loads(json.dumps(data))
    assert p.meta.trial == 4 and p.meta.objectives == (55.0, 1.0)
    data["meta"]["objective_names"] = ["hits"]
    with pytest.raises(ParamError, match=r"meta\.objective_names"):
        loads(json.dumps(data))


def test_a_search_range_comes_from_the_tree_unless_given():
    from engine import tune

    k1 = tune.parse_param("controller.k1")
    assert (k1.lo, k1.hi, k1.log) == (0.0, 200.0, False)
    w1 = tune.parse_param("controller.w1")  # 0.001 … 1e6 spans decades: a log scale
    assert (w1.lo, w1.hi, w1.log) == (0.001, 1e6, True)
    assert tune.parse_param("controller.k1=20:60:log").log
    assert tune.parse_param("observer.confirm_detections").integer
    assert tune.parse_param("planner.normal_law").choices == ("exact", "eq4")
    weight = tune.parse_param("controller.joint_weights.3")
    assert (weight.lo, weight.hi, weight.log) == (1e-6, 10.0, True)
    for bad, word in [
        ("controller.k1=20:300", "range"),
        ("controller.k1=60:20", "LO < HI"),
        ("controller.nope", "no key"),
        ("robot.left.urdf", "without choices"),
        ("controller.k1=0:50:log", "LO > 0"),
    ]:
        with pytest.raises(ParamError, match=word):
            tune.parse_param(bad)
    # a trial's values make a validated tree; one the tree refuses raises
    tree = tune.trial_tree(Params(), {"controller.k1": 55.0, "planner.normal_law": "eq4"})
    assert tree.controller.k1 == 55.0 and tree.planner.normal_law == "eq4"
    with pytest.raises(ParamError, match="racket_speed_limit"):
        tune.trial_tree(Params(), {"planner.racket_speed_limit": 5.0})
