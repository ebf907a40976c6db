"""The report's QP (§III-B) for one arm, assembled from tasks and limits:

    min_{θ̇, ν₁, ν₂}  ∂η₃/∂θᵀ θ̇ + θ̇ᵀ Q θ̇ + w₁ ν₁ᵀν₁ + w₂ ν₂ᵀν₂
    s.t.  ∂η₁/∂θᵀ θ̇ + ν₁ = −k₁ η₁ (+ feed-forward of the reference)     (engine.tasks)
          ∂η₂/∂θᵀ θ̇ + ν₂ ≥ −k₂ (η₂ − b₂),  ν₂ ≥ 0                      (engine.limits)
          θ̇_lo ≤ θ̇ ≤ θ̇_hi    (hard: the arm's velocity, acceleration and jerk limits,
                                  engine.limits.command_bounds)

with η₃ = −√det(JJᵀ) (manipulability). :func:`build_qp` stacks the rows into a plain
``qpsolvers.Problem`` over x = (θ̇, ν₁, ν₂), in qpsolvers' form ½xᵀPx + cᵀx, Gx ≤ h, Ax = b,
lb ≤ x ≤ ub; how a solver wants it laid out is the solver's business (engine.solver).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qpsolvers

from .kinematics import ArmState, manipulability_and_gradient
from .limits import Bounds, Limit, LimitRows, VelocityLimit
from .params import ControllerParams
from .tasks import Task


@dataclass(frozen=True)
class QPLayout:
    """Where each part of x = (θ̇, ν₁, ν₂) sits."""

    n: int
    n_eq: int
    n_ineq: int

    @property
    def size(self) -> int:
        return self.n + self.n_eq + self.n_ineq

    @property
    def dq(self) -> slice:
        return slice(0, self.n)

    @property
    def nu1(self) -> slice:
        return slice(self.n, self.n + self.n_eq)

    @property
    def nu2(self) -> slice:
        return slice(self.n + self.n_eq, self.size)


@dataclass
class BuiltQP:
    """One arm's QP at one instant."""

    problem: qpsolvers.Problem
    layout: QPLayout
    manipulability: float
    """√det(JJᵀ) at this instant"""


class QPBuilder:
    """Assembles successive QPs of one arm into reused buffers (same numbers as
    :func:`build_qp`, without allocating a problem per tick)."""

    def __init__(self) -> None:
        self._key: tuple | None = None

    def _buffers(self, lay: QPLayout, params: ControllerParams) -> qpsolvers.Problem:
        key = (lay, params.joint_weights, params.w1, params.w2)
        if key == self._key:
            return self._problem
        n, n_eq, n_ineq, N = lay.n, lay.n_eq, lay.n_ineq, lay.size
        P = np.zeros((N, N))
        P[lay.dq, lay.dq] = np.diag(2.0 * np.asarray(params.joint_weights, dtype=float))
        P[lay.nu1, lay.nu1] = 2.0 * params.w1 * np.eye(n_eq)
        P[lay.nu2, lay.nu2] = 2.0 * params.w2 * np.eye(n_ineq)
        G = np.zeros((n_ineq, N))
        G[:, lay.nu2] = -np.eye(n_ineq)
        A = np.zeros((n_eq, N))
        A[:, lay.nu1] = np.eye(n_eq)
        lb = np.concatenate((np.zeros(n), np.full(n_eq, -np.inf), np.zeros(n_ineq)))
        ub = np.concatenate((np.zeros(n), np.full(n_eq + n_ineq, np.inf)))
        self._problem = qpsolvers.Problem(
            P, np.zeros(N), G, np.zeros(n_ineq), A, np.zeros(n_eq), lb, ub
        )
        self._key = key
        return self._problem

    def build(
        self,
        tasks: list[Task],
        limits: list[Limit],
        state: ArmState,
        other: ArmState | None,
        params: ControllerParams,
        bounds: Bounds | None = None,
    ) -> BuiltQP:
        """The QP for one arm at one instant (tasks' targets already set), with ``bounds`` on
        θ̇ (the velocity limits when None).

        qpsolvers minimises ½xᵀPx + cᵀx, so P carries twice the report's quadratic weights.
        """
        task_rows = [t.rows(state, params) for t in tasks]
        limit_rows: list[LimitRows] = [
            r for r in (lim.rows(state, other, params) for lim in limits) if r is not None
        ]
        n = state.q.size
        lay = QPLayout(
            n, sum(r.target.size for r in task_rows), sum(r.value.size for r in limit_rows)
        )
        pb = self._buffers(lay, params)
        # η₃ = −√det(JJᵀ): minimising ∂η₃/∂θᵀθ̇ moves towards higher manipulability
        manipulability, grad = manipulability_and_gradient(state.J)
        cost = pb.q
        cost[:n] = -params.manipulability_weight * grad
        row = 0
        for r in task_rows:
            m = r.target.size
            pb.A[row : row + m, :n] = r.jacobian
            pb.b[row : row + m] = r.target
            row += m
        # ∂η₂/∂θᵀθ̇ + ν₂ ≥ −k₂(η₂ − b₂)  ⇔  −∂η₂/∂θᵀθ̇ − ν₂ ≤ k₂(η₂ − b₂)
        braking = params.limits == "robot"
        row = 0
        for r in limit_rows:
            m = r.value.size
            pb.G[row : row + m, :n] = -r.jacobian
            pb.h[row : row + m] = r.approach_rate(params.k2, braking)
            row += m
        if bounds is None:
            bounds = VelocityLimit().bounds(state, params)
        pb.lb[:n] = bounds.lower
        pb.ub[:n] = bounds.upper
        return BuiltQP(pb, lay, float(manipulability))


def build_qp(
    tasks: list[Task],
    limits: list[Limit],
    state: ArmState,
    other: ArmState | None,
    params: ControllerParams,
    bounds: Bounds | None = None,
) -> BuiltQP:
    """The QP of §III-B for one arm at one instant, as a fresh problem (pure: same inputs,
    same problem). The controller keeps one :class:`QPBuilder` and reuses its buffers."""
    return QPBuilder().build(tasks, limits, state, other, params, bounds)
