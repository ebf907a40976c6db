"""Benchmarks of the hot path (not tests: nothing here asserts a time).

    python tools/bench.py [--quick]

1. QP solvers on real problems of one arm, sampled from a running three-ball cascade: DAQP and
   OSQP through their own APIs (as the controller calls them) and through qpsolvers, quadprog
   and proxqp through qpsolvers. Median µs per solve.
2. A control tick and its parts during a three-ball cascade: the whole tick, the control part
   (sensing, filters, planner, both QPs), the world step, the state read, the filters, the
   planner, the controllers (QP build and solve) and one QP, the bookkeeping.
3. The tick against the number of balls, 1 to 5.
4. Headless real-time factor of every shipped preset.

Prints Markdown tables; quote medians (this machine is shared and noisy).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import qpsolvers

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine import presets  # noqa: E402
from engine.params import with_value  # noqa: E402
from engine.qp import build_qp  # noqa: E402
from engine.simulation import Simulation  # noqa: E402
from engine.solver import QPSolver, daqp_form  # noqa: E402


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def sample_problems(n: int) -> list:
    sim = Simulation(presets.load("three_ball_cascade"), seed=1)
    sim.run(1.0)
    problems = []
    ctrl = sim.controllers[0]
    while len(problems) < n:
        sim.step()
        if sim.metrics.ticks % 7 == 0:
            refs = sim.planner.references(sim.time)
            for task in ctrl.tasks:
                task.set_target(refs[0])
            built = build_qp(ctrl.tasks, ctrl.limits, sim.states[0], sim.states[1], ctrl.params)
            problems.append(built.problem)
    return problems


def bench_solvers(n: int) -> None:
    problems = sample_problems(n)
    print(f"\n### QP solvers ({n} problems of one arm, {problems[0].q.size} variables)\n")
    print("| solver | interface | median µs | p99 µs | max ‖θ̇ − θ̇_daqp‖ |")
    print("|---|---|---|---|---|")
    reference = [QPSolver("daqp").solve(pb).x[:7] for pb in problems]
    rows = [
        ("daqp", "kept workspace, `daqp.Model` (default)"),
        ("daqp", "own API, stacked each time, `daqp.solve`"),
        ("osqp", "own API, warm-started workspace"),
    ]
    rows += [(s, "qpsolvers") for s in ("daqp", "osqp", "quadprog", "proxqp")]
    for name, how in rows:
        if name not in qpsolvers.available_solvers:
            print(f"| {name} | {how} | not installed | | |")
            continue
        times, diffs = [], []
        if how == "qpsolvers":
            x_prev = None
            for pb, ref in zip(problems, reference, strict=True):
                t0 = time.perf_counter()
                sol = qpsolvers.solve_problem(pb, solver=name, initvals=x_prev)
                times.append(time.perf_counter() - t0)
                x_prev = sol.x
                diffs.append(float(np.max(np.abs(sol.x[:7] - ref))) if sol.found else np.inf)
        elif how.startswith("kept"):  # the controller's compiled path: DAQP's own form
            solver = QPSolver(name)
            for k, (pb, ref) in enumerate(zip(problems, reference, strict=True)):
                C, upper, lower, sense = daqp_form(pb)
                res = solver.solve_daqp_form(pb.P, pb.q, C, upper, lower, sense, same_H=k > 0)
                times.append(res.seconds)
                diffs.append(float(np.max(np.abs(res.x[:7] - ref))) if res.found else np.inf)
        else:
            solver = QPSolver(name)
            for pb, ref in zip(problems, reference, strict=True):
                res = solver.solve(pb)
                times.append(res.seconds)
                diffs.append(float(np.max(np.abs(res.x[:7] - ref))) if res.found else np.inf)
        t = np.array(times) * 1e6
        print(
            f"| {name} | {how} | {np.median(t):.1f} | {np.percentile(t, 99):.1f} | "
            f"{max(diffs):.1e} |"
        )


def _timed(obj, name: str, bucket: list, per=None):
    """Wrap ``obj.name`` (on this instance only) so that each call's time [ns] lands in
    ``bucket`` (divided by ``per(args)`` when given, skipped when that is 0)."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter_ns()
        out = inner(*args, **kwargs)
        dt = time.perf_counter_ns() - t0
        n = 1 if per is None else per(args)
        if n:
            bucket.append(dt / n)
        return out

    setattr(obj, name, wrapper)


def bench_tick(seconds: float) -> None:
    sim = Simulation(presets.load("three_ball_cascade"), seed=1)
    sim.run(1.0)
    sim.metrics.tick_ns.clear()
    sim.metrics.control_ns.clear()
    sim.metrics.qp_ns.clear()  # the warm-up is not counted
    parts: dict[str, list] = {
        k: []
        for k in (
            "world",
            "state",
            "filter",
            "estimates",
            "planner",
            "refs",
            "controller",
            "build",
            "count",
        )
    }
    _timed(sim.world, "step", parts["world"])
    for arm in sim.world.arms:
        _timed(arm, "read_state", parts["state"])
    _timed(sim.observer, "on_frame", parts["filter"], per=lambda a: len(a[1]))
    _timed(sim.observer, "estimates", parts["estimates"])
    _timed(sim.planner, "update", parts["planner"])
    _timed(sim.planner, "references", parts["refs"])
    for ctrl in sim.controllers:
        _timed(ctrl, "step", parts["controller"])
        _timed(ctrl.fast, "build", parts["build"])
    _timed(sim, "_drops_and_launches", parts["count"])
    _timed(sim.metrics, "racket_contacts", parts["count"])
    sim.run(seconds)
    m = sim.metrics
    ticks = m.tick_ns.count

    def row(name, ns, calls_per_tick=None):
        a = np.asarray(ns.values() if hasattr(ns, "values") else ns, dtype=float) / 1000.0
        share = " | "
        if calls_per_tick is not None and ticks:
            share = f" | {a.sum() / ticks:.1f}"
        print(f"| {name} | {np.median(a):.1f} | {np.percentile(a, 99):.1f}{share} |")

    print(f"\n### One tick of the three-ball cascade ({seconds:g} s simulated)\n")
    print("| part | median µs per call | p99 µs | mean µs per tick |")
    print("|---|---|---|---|")
    row("whole tick (world + control)", m.tick_ns, 1)
    row("control (camera, filters, planner, both QPs)", m.control_ns, 1)
    row("world step (DART)", parts["world"], 1)
    row("state read (J, transforms; per arm)", parts["state"], 2)
    row("one ball filter per frame (associate, predict, update)", parts["filter"])
    row("observer estimates (per frame)", parts["estimates"], 0)
    row("planner update (per frame)", parts["planner"], 0)
    row("planner references (per tick)", parts["refs"], 1)
    row("controller step, QP build + solve (per arm)", parts["controller"], 2)
    row("QP build (compiled kernel, per arm)", parts["build"], 2)
    row("one QP solve", m.qp_ns, 2)
    row("counting (contacts, drops, launches)", parts["count"], 1)


def bench_balls(seconds: float) -> None:
    """The tick against the number of balls in play (same robot, same controller)."""
    print(f"\n### The tick against the number of balls ({seconds:g} s simulated, seed 1)\n")
    print("| balls | preset | tick median µs | p99 µs | control median µs |")
    print("|---|---|---|---|---|")
    runs = [
        (1, "one_ball"),
        (2, "two_balls"),
        (3, "three_ball_cascade"),
        (4, "five_balls"),
        (5, "five_balls"),
    ]
    for balls, name in runs:
        p = presets.load(name)
        if p.balls.count != balls:
            p = with_value(p, "balls.count", balls)
        sim = Simulation(p, seed=1)
        sim.run(seconds)
        s = sim.summary()
        c = np.asarray(sim.metrics.control_ns.values(), dtype=float) / 1000.0
        print(
            f"| {balls} | {name} | {s['tick_us']['median']:.0f} | {s['tick_us']['p99']:.0f} |"
            f" {np.median(c):.0f} |"
        )


def bench_presets(seconds: float) -> None:
    print(f"\n### Headless real-time factor ({seconds:g} s simulated, seed 1)\n")
    print("| preset | balls | real-time factor | hits | drops |")
    print("|---|---|---|---|---|")
    for name in presets.list_presets():
        p = presets.load(name)
        sim = Simulation(p, seed=1)
        sim.run(seconds)
        s = sim.summary()
        print(
            f"| {name} | {s['balls']} | {s['real_time_factor']:.2f} | {s['hits']} | {s['drops']} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples")
    args = ap.parse_args()
    print(f"Machine: {machine()}")
    bench_solvers(150 if args.quick else 600)
    bench_tick(3.0 if args.quick else 15.0)
    bench_balls(3.0 if args.quick else 15.0)
    bench_presets(3.0 if args.quick else 15.0)


if __name__ == "__main__":
    main()
