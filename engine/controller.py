"""One arm's controller: the QP of §III-B (engine.qp, from engine.tasks and engine.limits)
solved every tick.

Every command stays within the arm's limits (engine.limits.command_bounds): the QP's hard
bounds are this tick's velocity, acceleration and jerk limits. A failed solve never raises:
the arm brakes as hard as those limits allow, the failure is counted and its message kept for
the status line.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .fastqp import FastQP, finish
from .kinematics import ArmState, Reference
from .limits import (
    BladeHeight,
    Bounds,
    CommandHistory,
    JointLimits,
    Limit,
    Separation,
    command_bounds,
)
from .params import ControllerParams
from .qp import QPBuilder
from .solver import QPSolver
from .tasks import NormalTask, PositionTask, Task


class ControlInfo(NamedTuple):
    """What one control step did (for metrics, plots and tests; a tuple: one is made per arm
    and tick, 0.5 µs to build against 1.6 µs for a frozen dataclass)."""

    found: bool
    qp_seconds: float
    message: str
    nu1_norm: float
    """‖ν₁‖ (equality slacks)"""
    nu2_norm: float
    """‖ν₂‖ (inequality slacks)"""
    manipulability: float
    position_error: float
    """‖p − p_ref‖ [m]"""
    fallbacks: int = 0
    """joints whose limits could not all be met this tick, and fell back to braking"""


class ArmController:
    """The tasks and limits of one arm, built once; gains and bounds are read from the
    parameters at every build, so :meth:`configure` only swaps the parameters (and the
    solver, when another one is chosen)."""

    def __init__(
        self, params: ControllerParams, n: int, *, blade_radius: float, dt: float = 0.001
    ) -> None:
        self.n = n
        self.dt = dt
        """the control period [s] (one world tick)"""
        self.failures = 0
        self.last_failure = ""
        self.history = CommandHistory.at_rest(n, dt)
        self.position = PositionTask()
        self.normal = NormalTask()
        self.tasks: list[Task] = [self.position, self.normal]
        self.limits: list[Limit] = [JointLimits(n), Separation(blade_radius), BladeHeight()]
        self.builder = QPBuilder()
        self.fast = FastQP(n)
        self.blade_radius = blade_radius
        self.solver: QPSolver | None = None
        self.configure(params)

    def configure(self, params: ControllerParams) -> None:
        self.params = params
        if self.solver is None or self.solver.name != params.solver:
            self.solver = QPSolver(params.solver)

    def reset(self) -> None:
        """The arm is at rest again (after a world reset)."""
        self.history = CommandHistory.at_rest(self.n, self.dt)
        self.failures = 0

    def step(
        self, state: ArmState, ref: Reference, other: ArmState | None
    ) -> tuple[np.ndarray, ControlInfo]:
        """Joint velocities [rad/s] for this tick."""
        if self.params.solver == "daqp":
            return self._step_compiled(state, ref, other)
        for task in self.tasks:
            task.set_target(ref)
        bounds, fallback = command_bounds(state, self.history, self.params)
        qp = self.builder.build(self.tasks, self.limits, state, other, self.params, bounds)
        problem, lay = qp.problem, qp.layout
        # the state comes from the encoders; what can go wrong is the reference or the gradient
        if not math.isfinite(float(problem.b.sum() + problem.q.sum())):
            res_found, seconds, message, x = False, 0.0, "QP has non-finite data", None
        else:
            res = self.solver.solve(problem)
            res_found, seconds, message, x = res.found, res.seconds, res.message, res.x
        e = state.p_racket - ref.p
        err = math.sqrt(e @ e)
        m = qp.manipulability
        fallbacks = int(fallback.sum())
        if res_found and x is not None:
            x = (x[lay.dq], x[lay.nu1], x[lay.nu2])
        return self._conclude(
            state, bounds, x if res_found else None, seconds, message, m, err, fallbacks
        )

    def _step_compiled(
        self, state: ArmState, ref: Reference, other: ArmState | None
    ) -> tuple[np.ndarray, ControlInfo]:
        """The same step through the compiled kernels (engine.fastqp) and DAQP's own form."""
        n = self.n
        fast = self.fast
        (H, f, C, upper, lower, sense), m = fast.build(
            state, ref, other, self.params, self.history, self.blade_radius
        )
        if fast.finite:
            res = self.solver.solve_daqp_form(H, f, C, upper, lower, sense, same_H=fast.same_H)
            if res.found:
                dq, a = np.empty(n), np.empty(n)
                nu1, nu2, err = finish(
                    res.x, lower, upper, self.history.u, self.dt, state.p_racket, ref.p, dq, a
                )
                self.history = CommandHistory(dq, a, self.dt)
                return dq, ControlInfo(True, res.seconds, "", nu1, nu2, m, err, fast.fallbacks)
            seconds, message = res.seconds, res.message
        else:
            seconds, message = 0.0, "QP has non-finite data"
        e = state.p_racket - ref.p
        bounds = Bounds(lower[:n], upper[:n])
        return self._conclude(
            state, bounds, None, seconds, message, m, math.sqrt(e @ e), fast.fallbacks
        )

    def _conclude(
        self,
        state: ArmState,
        bounds: Bounds,
        parts: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        seconds: float,
        message: str,
        m: float,
        err: float,
        fallbacks: int,
    ) -> tuple[np.ndarray, ControlInfo]:
        """The command from a solution's (θ̇, ν₁, ν₂), clipped to this tick's bounds, or, with
        none (``parts`` None), the brake; the history moves on either way."""
        if parts is None:
            self.failures += 1
            self.last_failure = message
            dq = self._brake(state, bounds)
            info = ControlInfo(False, seconds, message, 0.0, 0.0, m, err, fallbacks)
        else:
            x_dq, nu1, nu2 = parts
            dq = np.minimum(np.maximum(x_dq, bounds.lower), bounds.upper)
            nu = (math.sqrt(nu1 @ nu1), math.sqrt(nu2 @ nu2))
            info = ControlInfo(True, seconds, "", *nu, m, err, fallbacks)
        self.history = CommandHistory(dq, (dq - self.history.u) / self.dt, self.dt)
        return dq, info

    def _brake(self, state: ArmState, bounds) -> np.ndarray:
        """Without a solution: towards rest as fast as this tick's bounds allow."""
        return np.clip(np.zeros(self.n), bounds.lower, bounds.upper)
