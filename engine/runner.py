"""The engine's background thread: runs a :class:`Simulation` in (scaled) real time.

Only this thread touches the simulation (and so DART) once it has started. Other threads talk
to it through this class: they queue commands and parameter trees, which the thread applies
between ticks, and they read the latest frozen :class:`Snapshot` and :class:`Status`, which the
thread publishes. Work is done in chunks of at most ``CHUNK_S`` of wall time, so a long Step can
be paused or reset, and status, snapshots and :meth:`Runner.stop` never wait long.

Parameter changes are validated before anything changes: field by field in the caller's
thread, and a tree that rebuilds the world by building a test world in the engine's thread.
An exception inside the loop stops the clock, is kept (with its traceback) in the status and
printed to stderr; the thread stays alive and a reset (or new parameters) starts again.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections import deque
from concurrent.futures import Future
from typing import Any

from .bounds import MAX_STEP_TICKS
from .files import FileAccess
from .params import ParamError, Params, reset_keys, with_value
from .simulation import Simulation
from .snapshot import Snapshot, Status
from .world import check_params

CHUNK_S = 0.02
"""longest stretch of ticks between two looks at the command queue [s of wall time]"""
SPEED_RANGE = (0.05, 4.0)
"""simulated seconds per wall-clock second the runner accepts"""
CHECK_TIMEOUT_S = 30.0
"""longest a caller waits for the engine thread to build a test world [s]"""

__all__ = ["CHUNK_S", "SPEED_RANGE", "Runner", "Snapshot", "Status"]


class Runner:
    def __init__(
        self,
        params: Params,
        *,
        seed: int = 0,
        access: FileAccess | None = None,
        speed: float = 1.0,
        realtime: bool = True,
        snapshot_hz: float = 40.0,
    ) -> None:
        self.access = access or FileAccess()
        # built here, before the engine thread exists: until start() this thread owns it
        self.sim = Simulation(params, seed=seed, access=self.access)
        self._params = params
        self._joints = [len(arm.dofs) for arm in self.sim.world.arms]
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._edit_lock = threading.RLock()
        self._commands: deque[tuple[str, Any]] = deque()
        self._stop = False
        self._thread: threading.Thread | None = None
        self.realtime = realtime
        self._snapshot_period = 1.0 / snapshot_hz
        # engine-thread state
        self._paused = False
        self._speed = speed
        self._error = ""
        self._pending_reset: list[str] = []
        self._steps_left = 0
        self._rtf = 0.0
        self._anchor()
        # published
        self._snapshot: Snapshot = self.sim.snapshot()
        self._status = self._make_status()
        self.version = 0
        """incremented whenever the accepted parameter tree changes"""
        self.listeners: list = []
        """callables(params) told about every accepted tree (from the caller's thread)"""

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> None:
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._loop, name="engine", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the engine thread (it finishes its current chunk, at most ``CHUNK_S``)."""
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout)
            self._thread = None

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- commands (any thread) -----------------------------------------------------------------

    def _submit(self, kind: str, arg: Any = None) -> None:
        with self._wake:
            self._commands.append((kind, arg))
            self._wake.notify_all()

    def pause(self) -> None:
        self._submit("pause")

    def resume(self) -> None:
        self._submit("resume")

    def step_once(self, ticks: int = 1) -> None:
        """Pause, then advance ``ticks`` world ticks (in chunks: pause or reset stop it)."""
        if isinstance(ticks, bool) or not isinstance(ticks, int):
            raise ParamError("ticks", f"expected a whole number of ticks, got {ticks!r}")
        if not 1 <= ticks <= MAX_STEP_TICKS:
            raise ParamError("ticks", f"{ticks} is outside 1–{MAX_STEP_TICKS}")
        self._submit("step", ticks)

    def reset(self) -> None:
        self._submit("reset")

    def launch_ball(self) -> None:
        self._submit("launch")

    def drop_all(self) -> None:
        self._submit("drop_all")

    def set_speed(self, speed: float) -> None:
        lo, hi = SPEED_RANGE
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not lo <= speed <= hi:
            raise ParamError("speed", f"{speed!r} is outside {lo:g}–{hi:g}")
        self._submit("speed", float(speed))

    @property
    def params(self) -> Params:
        return self._params

    def update(self, key: str, value: Any) -> list[str]:
        """Set one dotted key; returns the keys that wait for a reset (raises ParamError)."""
        with self._edit_lock:  # read, modify and write the tree as one step
            return self._adopt(with_value(self._params, key, value))

    def set_params(self, params: Params) -> list[str]:
        """Adopt a whole validated tree (a preset); returns the keys that wait for a reset."""
        with self._edit_lock:
            return self._adopt(params)

    def _adopt(self, params: Params) -> list[str]:
        needs_reset = reset_keys(self._params, params)
        if needs_reset:
            joints = self._check(params)  # a robot that cannot load is refused now
        else:
            params.check_robot(self._joints)
            joints = self._joints
        with self._wake:
            self._params = params
            self._joints = joints
            self.version += 1
            self._commands.append(("params", params))
            self._wake.notify_all()
        for listener in list(self.listeners):
            listener(params)
        return needs_reset

    def _check(self, params: Params) -> list[int]:
        """Build a test world of ``params`` in the engine's thread (or here, before it runs)."""
        if not self.alive:
            return check_params(params, self.access)
        done: Future = Future()
        self._submit("check", (params, done))
        try:
            return done.result(timeout=CHECK_TIMEOUT_S)
        except TimeoutError:
            raise ParamError("robot", "the engine did not get to check the robot in time") from None

    def snapshot(self) -> Snapshot:
        with self._lock:
            return self._snapshot

    def status(self) -> Status:
        with self._lock:
            return self._status

    def wait_until(self, sim_time: float, timeout: float = 30.0) -> bool:
        """Block until the simulation passes ``sim_time`` (for tests and scripts)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.status().sim_time >= sim_time:
                return True
            time.sleep(0.005)
        return False

    # -- the loop (engine thread) --------------------------------------------------------------

    def _make_status(self) -> Status:
        state = "error" if self._error else ("paused" if self._paused else "running")
        return Status(
            state,
            self.sim.time,
            self._rtf,
            self._speed,
            self._error,
            tuple(self._pending_reset),
            self._steps_left,
        )

    def _publish(self, snapshot: bool) -> None:
        snap = self.sim.snapshot() if snapshot else None
        status = self._make_status()
        with self._lock:
            if snap is not None:
                self._snapshot = snap
            self._status = status

    def _apply(self, kind: str, arg: Any) -> None:
        sim = self.sim
        if kind == "pause":
            self._paused = True
            self._steps_left = 0
        elif kind == "resume":
            self._paused = False
            self._steps_left = 0
            self._anchor()
        elif kind == "speed":
            self._speed = arg
            self._anchor()
        elif kind == "params":
            self._pending_reset = sorted(set(self._pending_reset) | set(sim.apply(arg)))
        elif kind == "check":
            params, done = arg
            try:
                done.set_result(check_params(params, self.access))
            except Exception as e:  # the caller raises it
                done.set_exception(e)
        elif kind == "reset":
            self._steps_left = 0
            if self._pending_reset:
                sim.rebuild()
                self._pending_reset = []
            else:
                sim.reset()
            self._error = ""
            self._anchor()
        elif kind == "step":
            self._paused = True
            self._steps_left = arg
        elif kind == "launch":
            sim.launch_ball()
        elif kind == "drop_all":
            sim.drop_all()

    def _anchor(self) -> None:
        self._wall0 = time.perf_counter()
        self._sim0 = self.sim.time
        self._rtf_wall, self._rtf_sim = self._wall0, self._sim0

    def _loop(self) -> None:
        self._anchor()
        last_snap = 0.0
        while True:
            with self._wake:
                if self._stop:
                    return
                commands = list(self._commands)
                self._commands.clear()
                busy = self._steps_left > 0 or not (self._paused or self._error)
                if not commands and not busy:
                    self._wake.wait(timeout=0.05)
            try:
                for kind, arg in commands:
                    self._apply(kind, arg)
                if self._steps_left > 0:
                    self._run_steps()
                elif not (self._paused or self._error):
                    self._run_chunk()
            except Exception:  # keep the thread alive; say what happened
                self._error = traceback.format_exc()
                self._paused = True
                self._steps_left = 0
                print(f"engine error at t={self.sim.time:.3f} s:\n{self._error}", file=sys.stderr)
            now = time.perf_counter()
            if now - self._rtf_wall >= 0.5:
                self._rtf = max(self.sim.time - self._rtf_sim, 0.0) / (now - self._rtf_wall)
                self._rtf_wall, self._rtf_sim = now, self.sim.time
            due = now - last_snap >= self._snapshot_period or bool(commands)
            try:
                self._publish(snapshot=due)
            except Exception:
                self._error = traceback.format_exc()
                self._publish(snapshot=False)
            if due:
                last_snap = now

    def _run_steps(self) -> None:
        """Advance a Step command by at most ``CHUNK_S`` of wall time."""
        t0 = time.perf_counter()
        while self._steps_left > 0:
            self.sim.step()
            self._steps_left -= 1
            if time.perf_counter() - t0 > CHUNK_S:
                break

    def _run_chunk(self) -> None:
        sim = self.sim
        dt = sim.world.dt
        if not self.realtime:
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < CHUNK_S:
                sim.step()
            return
        now = time.perf_counter()
        target = self._sim0 + (now - self._wall0) * self._speed
        behind = target - sim.time
        if behind > 0.1 * max(self._speed, 1.0):  # cannot keep up: do not build a debt
            self._wall0, self._sim0 = now, sim.time
            target = sim.time + 0.02 * self._speed
        steps = 0
        t_chunk = time.perf_counter()
        while sim.time + dt / 2 < target and steps < 200:
            sim.step()
            steps += 1
            if time.perf_counter() - t_chunk > CHUNK_S:
                break
        if steps == 0:
            ahead = sim.time - target
            time.sleep(min(max(ahead / self._speed, 0.0005), 0.005))
