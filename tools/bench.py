"""Benchmarks of the hot path (not tests: nothing here asserts a time).

    python tools/bench.py [--quick]

1. QP solvers on real problems of one arm, sampled from a running three-ball cascade: DAQP and
   OSQP through their own APIs (as the controller calls them) and through qpsolvers, quadprog
   and proxqp through qpsolvers. Median µs per solve.
2. A control tick and its parts during a three-ball cascade: the whole tick, the control part
   (sensing, filters, planner, both QPs), one QP, one ball filter's predict+update, the world
   step.
3. Headless real-time factor of every shipped preset.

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
from engine.qp import build_qp  # noqa: E402
from engine.simulation import Simulation  # noqa: E402
from engine.solver import QPSolver  # noqa: E402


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
    rows = [("daqp", "own API (default)"), ("osqp", "own API, warm-started workspace")]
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


def bench_tick(seconds: float) -> None:
    sim = Simulation(presets.load("three_ball_cascade"), seed=1)
    sim.run(1.0)
    sim.metrics.tick_ns.clear()
    sim.metrics.control_ns.clear()
    sim.metrics.qp_ns.clear()  # the warm-up is not counted
    filter_ns = []
    original = sim.observer.on_frame

    def timed(t, points):
        t0 = time.perf_counter_ns()
        original(t, points)
        if len(points):
            filter_ns.append((time.perf_counter_ns() - t0) / len(points))

    sim.observer.on_frame = timed
    world_ns = []
    step = sim.world.step

    def timed_step():
        t0 = time.perf_counter_ns()
        out = step()
        world_ns.append(time.perf_counter_ns() - t0)
        return out

    sim.world.step = timed_step
    sim.run(seconds)
    m = sim.metrics

    def row(name, ns):
        a = np.asarray(ns.values() if hasattr(ns, "values") else ns) / 1000.0
        print(f"| {name} | {np.median(a):.1f} | {np.percentile(a, 99):.1f} |")

    print(f"\n### One tick of the three-ball cascade ({seconds:g} s simulated)\n")
    print("| part | median µs | p99 µs |")
    print("|---|---|---|")
    row("whole tick (world + control)", m.tick_ns)
    row("control (camera, filters, planner, both QPs)", m.control_ns)
    row("one QP solve", m.qp_ns)
    row("one ball filter (associate, predict, update)", filter_ns)
    row("world step (DART)", world_ns)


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
    bench_presets(3.0 if args.quick else 15.0)


if __name__ == "__main__":
    main()
