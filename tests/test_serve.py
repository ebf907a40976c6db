"""`juggle serve` as a process: it stops within a second of SIGTERM, even in the middle of a
long Step; and a long headless run keeps its memory flat."""

import signal
import subprocess
import sys
import time
from pathlib import Path

from engine import presets
from engine.simulation import Simulation
from tests.cli import ROOT
from tests.conftest_web import Client, free_port, wait_for


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def test_serve_stops_within_a_second_of_sigterm_even_mid_step():
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "serve", "--preset", "one_ball", "--port", str(port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        line = ""
        while "dashboard at" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        assert "dashboard at" in line
        client = Client(f"ws://127.0.0.1:{port}")
        wait_for(lambda: client.replayed, timeout=20)
        ticks = client.one(label="ticks per step")
        client.set_value(ticks.uuid, 5000)
        time.sleep(0.3)
        client.click(client.one(label="Step").uuid)
        time.sleep(0.5)  # mid-Step: 5 simulated seconds take longer than this
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=10)
        elapsed = time.monotonic() - t0
        client.close()
        assert code == 0
        assert elapsed < 1.0, f"took {elapsed:.2f} s to stop"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_long_run_keeps_its_memory_flat():
    """After a warm-up, half a minute of simulation adds (almost) nothing: counters run,
    events sit in ring buffers, distributions in fixed-size reservoirs. (tools/soak.py
    measures 20 minutes of the cascade; the README has the numbers.)"""
    sim = Simulation(presets.load("one_ball"), seed=1)
    sim.run(10.0)
    before = rss_mb()
    sim.run(30.0)
    grown = rss_mb() - before
    assert sim.metrics.hits > 25
    assert grown < 10.0, f"RSS grew {grown:.1f} MB"
