"""The engine's background thread: parameters from other threads, pacing, errors."""

import threading
import time

import pytest

from engine import presets
from engine.params import ParamError
from engine.runner import Runner


@pytest.fixture()
def runner():
    r = Runner(presets.load("one_ball"), seed=1, speed=4.0)
    r.start()
    yield r
    r.stop()


def test_parameters_from_other_threads_reach_the_engine(runner):
    assert runner.wait_until(0.3)
    errors = []

    def writer(k1):
        try:
            runner.update("controller.k1", k1)
        except Exception as e:  # pragma: no cover - would fail the test
            errors.append(e)

    threads = [threading.Thread(target=writer, args=(10.0 + i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    final = runner.params.controller.k1
    deadline = time.monotonic() + 5
    while runner.sim.controllers[0].params.k1 != final and time.monotonic() < deadline:
        time.sleep(0.01)
    assert runner.sim.controllers[0].params.k1 == final
    assert runner.sim.params.controller.k1 == final


def test_bad_value_is_refused_and_nothing_changes(runner):
    before = runner.params
    with pytest.raises(ParamError, match=r"controller\.k2"):
        runner.update("controller.k2", float("nan"))
    with pytest.raises(ParamError, match=r"robot\.left\.tip_link"):
        runner.update("robot.left.tip_link", "nowhere")
    assert runner.params == before
    assert runner.status().state == "running"


def test_pause_step_and_reset(runner):
    assert runner.wait_until(0.2)
    runner.pause()
    time.sleep(0.1)
    t = runner.sim.time
    time.sleep(0.2)
    assert runner.sim.time == t
    assert runner.status().state == "paused"
    runner.step_once(5)
    deadline = time.monotonic() + 2
    while runner.sim.time < t + 0.005 - 1e-9 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert abs(runner.sim.time - (t + 0.005)) < 1e-9
    runner.reset()
    deadline = time.monotonic() + 2
    while runner.sim.time != 0.0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert runner.sim.time == 0.0 and runner.sim.metrics.hits == 0


def test_reset_only_change_waits_for_reset(runner):
    pending = runner.update("world.ball_radius_m", 0.021)
    assert pending == ["world.ball_radius_m"]
    time.sleep(0.1)
    assert runner.status().pending_reset == ("world.ball_radius_m",)
    assert runner.sim.world.radius == 0.02
    runner.reset()
    deadline = time.monotonic() + 5
    while runner.status().pending_reset and time.monotonic() < deadline:
        time.sleep(0.01)
    assert runner.status().pending_reset == ()
    assert runner.sim.world.radius == 0.021


def test_an_exception_in_the_engine_is_reported_not_swallowed(runner, capsys):
    assert runner.wait_until(0.1)
    original = runner.sim.step

    def broken():
        raise RuntimeError("simulated fault")

    runner.sim.step = broken
    deadline = time.monotonic() + 3
    while runner.status().state != "error" and time.monotonic() < deadline:
        time.sleep(0.01)
    status = runner.status()
    assert status.state == "error"
    assert "simulated fault" in status.error and "Traceback" in status.error
    assert runner.alive  # the thread lives on
    assert "simulated fault" in capsys.readouterr().err
    runner.sim.step = original
    runner.reset()
    runner.resume()
    deadline = time.monotonic() + 3
    while runner.status().state != "running" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert runner.status().state == "running"
    assert runner.wait_until(0.05)


def test_real_time_pacing():
    """At a speed the machine can easily keep (a quarter of real time), the runner follows the
    wall clock: never ahead of it, and not far behind."""
    r = Runner(presets.load("one_ball"), seed=1, speed=0.25)
    r.start()
    try:
        assert r.wait_until(0.01, timeout=10)
        t0, s0 = time.monotonic(), r.status().sim_time
        time.sleep(2.0)
        elapsed = time.monotonic() - t0
        advanced = r.status().sim_time - s0
        assert advanced <= 0.25 * elapsed + 0.03
        assert advanced >= 0.2 * elapsed
    finally:
        r.stop()


def test_a_long_step_can_be_interrupted_and_never_blocks_status_or_stop():
    r = Runner(presets.load("one_ball"), seed=1)
    r.start()
    try:
        r.step_once(100_000)  # 100 s of simulation: far more than a test waits for
        deadline = time.monotonic() + 5
        while r.status().steps_left == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        t_status = time.monotonic()
        first = r.status()
        assert time.monotonic() - t_status < 0.05  # status does not wait for the step
        assert first.state == "paused" and first.steps_left > 0
        time.sleep(0.2)
        assert r.status().sim_time > first.sim_time  # it is stepping, in chunks
        r.reset()
        deadline = time.monotonic() + 2
        while r.status().steps_left and time.monotonic() < deadline:
            time.sleep(0.005)
        assert r.status().steps_left == 0 and r.status().sim_time < 0.5
        r.step_once(100_000)
        time.sleep(0.1)
        t_stop = time.monotonic()
    finally:
        r.stop()
    assert time.monotonic() - t_stop < 1.0
    assert not r.alive


@pytest.mark.parametrize("ticks", [0, -1, 2.5, 10**9, True])
def test_a_bad_step_count_is_refused(runner, ticks):
    with pytest.raises(ParamError, match="ticks"):
        runner.step_once(ticks)


def test_speed_outside_its_range_is_refused(runner):
    for speed in (0.01, 100.0, float("nan")):
        with pytest.raises(ParamError, match="speed"):
            runner.set_speed(speed)


def test_a_tree_that_does_not_fit_the_robot_is_refused_whole(runner):
    before = runner.params
    with pytest.raises(ParamError, match=r"controller\.joint_weights.*7 joints"):
        runner.update("controller.joint_weights", [0.01] * 8)
    assert runner.params == before
