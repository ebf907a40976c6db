"""One arm's controller: the QP of §III-B (engine.tasks) solved every tick.

A failed solve never raises: the arm holds (zero joint velocity), the failure is counted and
its message kept for the status line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import ArmState
from .params import ControllerParams
from .planner import Reference
from .solver import QPSolver
from .tasks import (
    JointLimits,
    Limit,
    NormalTask,
    PositionTask,
    QPBuilder,
    Separation,
    Task,
    Weights,
    Workspace,
)


@dataclass
class ControlInfo:
    """What one control step did (for metrics, plots and tests)."""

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


class ArmController:
    def __init__(self, params: ControllerParams, n: int, *, blade_radius: float) -> None:
        self.n = n
        self.blade_radius = blade_radius
        self.failures = 0
        self.last_failure = ""
        self.configure(params)

    def configure(self, params: ControllerParams) -> None:
        """Rebuild the tasks, limits, weights and solver from ``params`` (not per tick)."""
        self.params = params
        self.position = PositionTask(params.k1)
        self.normal = NormalTask(params.k1_orientation)
        self.tasks: list[Task] = [self.position, self.normal]
        self.limits: list[Limit] = [
            JointLimits(self.n, params.joint_margin_rad),
            Separation(params.separation_m, self.blade_radius),
            Workspace(params.racket_z_min_m),
        ]
        joint = np.array(params.joint_weights, dtype=float)
        if joint.size != self.n:
            joint = np.resize(joint, self.n)  # a preset for another arm: repeat its weights
        self.weights = Weights(
            joint=joint,
            w1=params.w1,
            w2=params.w2,
            manipulability=params.manipulability_weight,
            k2=params.k2,
            velocity_scale=params.velocity_scale,
        )
        if getattr(self, "solver", None) is None or self.solver.name != params.solver:
            self.solver = QPSolver(params.solver)
        self.builder = QPBuilder(self.tasks, self.limits, self.weights, self.n)

    def step(
        self, state: ArmState, ref: Reference, other: ArmState | None
    ) -> tuple[np.ndarray, ControlInfo]:
        """Joint velocities [rad/s] for this tick."""
        problem = self.builder.build(state, ref, other)
        lay = self.builder.layout
        # the state comes from the encoders; what can go wrong is the reference or the gradient
        if not math.isfinite(float(problem.b.sum() + problem.q.sum())):
            res_found, seconds, message, x = False, 0.0, "QP has non-finite data", None
        else:
            res = self.solver.solve(problem)
            res_found, seconds, message, x = res.found, res.seconds, res.message, res.x
        e = state.p_racket - ref.p
        err = float(np.sqrt(e @ e))
        m = self.builder.manipulability
        if not res_found or x is None:
            self.failures += 1
            self.last_failure = message
            return np.zeros(self.n), ControlInfo(False, seconds, message, 0.0, 0.0, m, err)
        dq = np.clip(x[lay.dq], -state.dq_max, state.dq_max)
        nu1, nu2 = x[lay.nu1], x[lay.nu2]
        info = ControlInfo(
            True, seconds, "", float(np.sqrt(nu1 @ nu1)), float(np.sqrt(nu2 @ nu2)), m, err
        )
        return dq, info
