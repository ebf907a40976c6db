"""What the snapshot tells the dashboard besides the scene: the errors k₁ acts on, the landing
error, the balls waiting to enter, and Drop all counted as drops."""

from __future__ import annotations

import math

import numpy as np

from engine import presets
from engine.simulation import Simulation


def test_the_snapshot_carries_the_errors_the_gains_act_on():
    sim = Simulation(presets.load("one_ball"))
    normals, landings = [], []
    for _ in range(25):  # 2.5 s: a few hits
        sim.run(0.1)
        snap = sim.snapshot()
        normals += [a.normal_error for a in snap.arms]
        if snap.last_landing_error_mm is not None:
            landings.append(snap.last_landing_error_mm)
    assert all(0.0 <= x < math.radians(30) for x in normals) and max(normals) > 0.0
    assert landings and all(0.0 <= x < 200.0 for x in landings)
    last = sim.metrics.recent_hits[-1]
    if last.landing is not None:
        assert sim.snapshot().last_landing_error_mm == last.landing * 1000


def test_drop_all_counts_its_balls_as_drops_and_ends_the_run():
    sim = Simulation(presets.load("two_balls"))
    sim.run(2.0)
    before = sim.snapshot()
    in_play = int(np.count_nonzero(before.ball_active))
    assert in_play == 2 and before.consecutive > 0
    sim.drop_all()
    after = sim.snapshot()
    assert after.drops == before.drops + in_play
    assert after.consecutive == 0 and after.max_consecutive == before.max_consecutive
    assert not after.ball_active.any() and after.balls_waiting == 2
    sim.run(1.0)
    assert sim.snapshot().balls_waiting < 2  # they come back
