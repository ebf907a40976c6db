"""Compile the engine's numba kernels once, into numba's on-disk cache (``make install`` runs
this): without it the first run of a fresh checkout stalls for about 45 s (this machine) at
its first tick and its first camera frames while the kernels compile, and a dashboard opened
then shows balls that do not move.

    python -m engine.warmup

It runs a short headless three-ball cascade, which calls every kernel of the default engine
(controller, references, planner, observer, metrics), then the planner's two paths such a
short run may not take: a racket sent back to rest, and the readable plan its kernels leave
the rare tilt at its limit to. Later runs load them from the cache.
"""

from __future__ import annotations

import time

from . import presets
from .simulation import Simulation

SECONDS = 1.5
"""simulated: past the first camera frames, the first tracks and the first plans"""


def main() -> None:
    t0 = time.perf_counter()
    print("engine: compiling its kernels into numba's cache (once per checkout) ...", flush=True)
    sim = Simulation(presets.load("three_ball_cascade"), seed=0)
    sim.run(SECONDS)
    planner = sim.planner
    planner.arms[0]._to_rest(sim.time)
    if planner.arrivals:
        planner._plan_hit_readable(planner.arrivals[0], planner.arrivals, None)
    print(f"engine: kernels ready ({time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
