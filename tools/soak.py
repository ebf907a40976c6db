"""Memory over a long headless run: RSS now and then, to show it stays flat (a benchmark).

    python tools/soak.py [--preset NAME] [--duration S] [--every S] [--seed K]

Prints one line per sample (simulated time, RSS in MB) and, at the end, the growth after the
first minute. Nothing here asserts anything; tests/test_serve.py does, on a shorter run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine import presets  # noqa: E402
from engine.simulation import Simulation  # noqa: E402


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="three_ball_cascade")
    ap.add_argument("--duration", type=float, default=1200.0)
    ap.add_argument("--every", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    sim = Simulation(presets.load(args.preset), seed=args.seed)
    samples = []
    t = 0.0
    while t < args.duration - 1e-9:
        step = min(args.every, args.duration - t)
        sim.run(step)
        t += step
        samples.append((t, rss_mb()))
        print(f"t = {t:7.1f} s  RSS {samples[-1][1]:7.1f} MB  hits {sim.metrics.hits}", flush=True)
    first = next((r for tt, r in samples if tt >= 60.0 - 1e-9), samples[0][1])
    print(f"growth after the first minute: {samples[-1][1] - first:+.1f} MB")


if __name__ == "__main__":
    main()
