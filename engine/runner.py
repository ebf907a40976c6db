"""The engine's background thread: runs a :class:`Simulation` in (scaled) real time.

Other threads talk to it only through this class: they submit parameter trees and commands,
which the thread applies at a tick boundary, and they read the latest :class:`Snapshot`.
Parameter changes are validated in the caller's thread, so a bad value is refused with a
:class:`ParamError` before anything changes. An exception inside the loop stops the clock,
is kept (with its traceback) in :attr:`Runner.error` and printed to stderr; the thread stays
alive and a reset (or new parameters) starts again.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .params import ParamError, Params, changed_keys, field_meta, with_value
from .simulation import PROJECT_ROOT, Simulation, Snapshot
from .world import check_params


@dataclass
class Status:
    state: str
    """'running', 'paused' or 'error'"""
    sim_time: float
    real_time_factor: float
    speed: float
    error: str
    pending_reset: list[str]
    """changed keys that take effect at the next reset"""


class Runner:
    def __init__(
        self,
        params: Params,
        *,
        seed: int = 0,
        root: Path = PROJECT_ROOT,
        speed: float = 1.0,
        realtime: bool = True,
        snapshot_hz: float = 40.0,
    ) -> None:
        self.root = root
        self.sim = Simulation(params, seed=seed, root=root)
        self._params = params
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._edit_lock = threading.RLock()
        self._commands: deque[tuple[str, Any]] = deque()
        self._paused = False
        self._speed = speed
        self.realtime = realtime
        self._snapshot_period = 1.0 / snapshot_hz
        self._snapshot: Snapshot | None = self.sim.snapshot()
        self._stop = False
        self._thread: threading.Thread | None = None
        self.error = ""
        self._pending_reset: list[str] = []
        self._rtf = 0.0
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

    def stop(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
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
        self._submit("step", ticks)

    def reset(self) -> None:
        self._submit("reset")

    def launch_ball(self) -> None:
        self._submit("launch")

    def drop_all(self) -> None:
        self._submit("drop_all")

    def set_speed(self, speed: float) -> None:
        if not (0.01 <= speed <= 100.0):
            raise ParamError("speed", f"{speed!r} is outside 0.01–100")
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
        changed = changed_keys(self._params, params)
        needs_reset = [k for k in changed if field_meta(k).reset]
        if needs_reset:
            check_params(params, self.root)  # a robot that cannot load is refused now
        with self._wake:
            self._params = params
            self.version += 1
            self._commands.append(("params", params))
            self._wake.notify_all()
        for listener in list(self.listeners):
            listener(params)
        return needs_reset

    def snapshot(self) -> Snapshot | None:
        return self._snapshot

    def status(self) -> Status:
        with self._lock:
            paused = self._paused
            state = "error" if self.error else ("paused" if paused else "running")
            return Status(
                state, self.sim.time, self._rtf, self._speed, self.error, list(self._pending_reset)
            )

    def wait_until(self, sim_time: float, timeout: float = 30.0) -> bool:
        """Block until the simulation passes ``sim_time`` (for tests and scripts)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.sim.time >= sim_time:
                return True
            time.sleep(0.005)
        return False

    # -- the loop (engine thread) --------------------------------------------------------------

    def _apply(self, kind: str, arg: Any) -> None:
        sim = self.sim
        if kind == "pause":
            self._paused = True
        elif kind == "resume":
            self._paused = False
            self._anchor()
        elif kind == "speed":
            self._speed = arg
            self._anchor()
        elif kind == "params":
            self._pending_reset = sorted(set(self._pending_reset) | set(sim.apply(arg)))
        elif kind == "reset":
            if self._pending_reset:
                sim.rebuild()
                self._pending_reset = []
            else:
                sim.reset()
            self.error = ""
            self._anchor()
        elif kind == "step":
            for _ in range(int(arg)):
                sim.step()
        elif kind == "launch":
            sim.launch_ball()
        elif kind == "drop_all":
            sim.drop_all()

    def _anchor(self) -> None:
        self._wall0 = time.perf_counter()
        self._sim0 = self.sim.time

    def _loop(self) -> None:
        self._anchor()
        last_snap = 0.0
        rtf_wall, rtf_sim = time.perf_counter(), self.sim.time
        while True:
            with self._wake:
                if self._stop:
                    return
                commands = list(self._commands)
                self._commands.clear()
                idle = (self._paused or bool(self.error)) and not commands
                if idle:
                    self._wake.wait(timeout=0.05)
            try:
                for kind, arg in commands:
                    with self._lock:
                        self._apply(kind, arg)
                if not (self._paused or self.error):
                    self._run_chunk()
            except Exception:  # keep the thread alive; say what happened
                self.error = traceback.format_exc()
                print(f"engine error at t={self.sim.time:.3f} s:\n{self.error}", file=sys.stderr)
                with self._lock:
                    self._paused = True
            now = time.perf_counter()
            if now - last_snap >= self._snapshot_period or commands:
                try:
                    self._snapshot = self.sim.snapshot()
                except Exception:
                    self.error = traceback.format_exc()
                last_snap = now
            if now - rtf_wall >= 0.5:
                self._rtf = (self.sim.time - rtf_sim) / (now - rtf_wall)
                rtf_wall, rtf_sim = now, self.sim.time

    def _run_chunk(self) -> None:
        sim = self.sim
        dt = sim.world.dt
        if not self.realtime:
            for _ in range(20):
                sim.step()
            return
        now = time.perf_counter()
        target = self._sim0 + (now - self._wall0) * self._speed
        behind = target - sim.time
        if behind > 0.1 * max(self._speed, 1.0):  # cannot keep up: do not build a debt
            self._anchor()
            target = sim.time + 0.02 * self._speed
        steps = 0
        t_chunk = time.perf_counter()
        while sim.time + dt / 2 < target and steps < 200:
            sim.step()
            steps += 1
            if time.perf_counter() - t_chunk > 0.02:
                break
        if steps == 0:
            ahead = sim.time - target
            time.sleep(min(max(ahead / self._speed, 0.0005), 0.005))
