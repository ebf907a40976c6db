"""The report's QP (§III-B) for one arm, as small task and limit classes and one pure builder.

    min_{θ̇, ν₁, ν₂}  ∂η₃/∂θᵀ θ̇ + θ̇ᵀ Q θ̇ + w₁ ν₁ᵀν₁ + w₂ ν₂ᵀν₂
    s.t.  ∂η₁/∂θᵀ θ̇ + ν₁ = −k₁ η₁ (+ feed-forward of the reference)
          ∂η₂/∂θᵀ θ̇ + ν₂ ≥ −k₂ (η₂ − b₂)
          −θ̇_max ≤ θ̇ ≤ θ̇_max

with η₃ = −√det(JJᵀ) (manipulability). Each equality task gives its rows (∂η₁/∂θ, right-hand
side); each limit gives its rows (∂η₂/∂θ, η₂, b₂). :func:`build_qp` stacks them into a
``qpsolvers.Problem`` over x = (θ̇, ν₁, ν₂); nothing here touches DART.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import qpsolvers

from .kinematics import ArmState, manipulability_and_gradient, normal_error
from .planner import Reference


@dataclass
class Rows:
    """Rows of a task: ``jacobian`` θ̇ (+ ν) = ``target`` for an equality task."""

    jacobian: np.ndarray
    target: np.ndarray


@dataclass
class LimitRows:
    """Rows of a limit: ``jacobian`` θ̇ + ν ≥ −k₂ (``value`` − ``bound``)."""

    jacobian: np.ndarray
    value: np.ndarray
    bound: np.ndarray


class Task:
    """An equality task η₁ → 0 with its own slack."""

    dim: int = 0

    def rows(self, state: ArmState, ref: Reference) -> Rows:
        raise NotImplementedError


class PositionTask(Task):
    """Blade centre to the reference: J_v θ̇ + ν = v_ref − k₁ (p − p_ref)."""

    dim = 3

    def __init__(self, gain: float) -> None:
        self.gain = gain
        """k₁ [1/s]"""

    def error(self, state: ArmState, ref: Reference) -> np.ndarray:
        return state.p_racket - ref.p

    def rows(self, state: ArmState, ref: Reference) -> Rows:
        return Rows(state.J[:3], ref.v - self.gain * self.error(state, ref))


class NormalTask(Task):
    """Blade normal to the reference normal, by the unit-quaternion error.

    ε = vector part of the shortest rotation from n to n_ref (it lies in the blade plane).
    The two rows are the angular Jacobian projected on the blade plane's axes (u, v):
    [u; v] J_ω θ̇ + ν = [u; v] (ω_ref + 2 k₁ ε). Spin about the normal is left free.
    """

    dim = 2

    def __init__(self, gain: float) -> None:
        self.gain = gain

    def error(self, state: ArmState, ref: Reference) -> np.ndarray:
        return normal_error(state.normal, ref.n)

    def rows(self, state: ArmState, ref: Reference) -> Rows:
        B = state.R_racket[:, :2].T  # blade axes u, v (world frame), 2×3
        w = ref.w + 2.0 * self.gain * self.error(state, ref)
        return Rows(B @ state.J[3:], B @ w)


class Limit:
    """An inequality task η₂ ≥ b₂ with a slack per row."""

    dim: int = 0

    def rows(self, state: ArmState, other: ArmState | None) -> LimitRows:
        raise NotImplementedError


class JointLimits(Limit):
    """θ − θ_min ≥ margin and θ_max − θ ≥ margin for every joint."""

    def __init__(self, n: int, margin: float) -> None:
        self.n = n
        self.dim = 2 * n
        self.margin = margin
        self._jac = np.vstack((np.eye(n), -np.eye(n)))
        self._bound = np.full(2 * n, margin)

    def rows(self, state: ArmState, other: ArmState | None) -> LimitRows:
        value = np.concatenate((state.q - state.q_min, state.q_max - state.q))
        return LimitRows(self._jac, value, self._bound)


class Separation(Limit):
    """Smallest distance between this arm's blade/wrist and the other arm's, minus their
    radii, stays above b₂. The other arm is taken as fixed over the tick."""

    dim = 1

    def __init__(self, min_gap: float, blade_radius: float, wrist_radius: float = 0.06) -> None:
        self.min_gap = min_gap
        radii = (blade_radius, wrist_radius)
        self._radii_sum = [[a + b for b in radii] for a in radii]
        self._value = np.zeros(1)
        self._bound = np.array([min_gap])

    def rows(self, state: ArmState, other: ArmState | None) -> LimitRows:
        if other is None:
            return LimitRows(np.zeros((1, state.q.size)), np.array([1e3]), np.array([0.0]))
        mine = (state.p_racket.tolist(), state.p_wrist.tolist())
        theirs = (other.p_racket.tolist(), other.p_wrist.tolist())
        best = (math.inf, 0, 0, 1.0)
        for i in range(2):
            for j in range(2):
                centre = math.dist(mine[i], theirs[j])
                gap = centre - self._radii_sum[i][j]
                if gap < best[0]:
                    best = (gap, i, j, centre)
        gap, i, j, centre = best
        u = (np.array(mine[i]) - np.array(theirs[j])) / max(centre, 1e-9)
        jac = (u @ (state.J[:3] if i == 0 else state.point_jacobian(state.p_wrist)))[None, :]
        self._value[0] = gap
        return LimitRows(jac, self._value, self._bound)


class Workspace(Limit):
    """The blade centre stays above a height: p_z ≥ z_min."""

    dim = 1

    def __init__(self, z_min: float) -> None:
        self.z_min = z_min

    def rows(self, state: ArmState, other: ArmState | None) -> LimitRows:
        return LimitRows(state.J[2:3], state.p_racket[2:3], np.array([self.z_min]))


@dataclass
class Weights:
    """The scalar parts of the objective and the limits' gain."""

    joint: np.ndarray
    """diagonal of Q"""
    w1: float
    w2: float
    manipulability: float
    k2: float
    velocity_scale: float = 1.0


@dataclass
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


class StackedProblem(qpsolvers.Problem):
    """A ``qpsolvers.Problem`` whose constraints also sit stacked the way DAQP takes them.

    ``C = [G; A]`` with bounds ``lower ≤ (x, C x) ≤ upper``; ``G``, ``A``, ``h``, ``b``, ``lb``
    and ``ub`` are views into these, so either form can be read without copying.
    """

    C: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    sense: np.ndarray
    """DAQP's row kinds: 0 inequality, 5 equality"""


class QPBuilder:
    """Assembles the QP of §III-B for fixed tasks, limits and weights.

    The parts that do not change between ticks (P, the slack identities, the velocity
    bounds' layout) are built once; each :meth:`build` only writes the rows that depend on
    the arm's state, into the same buffers, and returns the same problem object.
    """

    def __init__(self, tasks: list[Task], limits: list[Limit], weights: Weights, n: int) -> None:
        self.tasks = tasks
        self.limits = limits
        self.weights = weights
        n_eq = sum(t.dim for t in tasks)
        n_ineq = sum(lim.dim for lim in limits)
        lay = QPLayout(n, n_eq, n_ineq)
        self.layout = lay
        N = lay.size
        P = np.zeros((N, N))
        P[lay.dq, lay.dq] = np.diag(2.0 * weights.joint)
        P[lay.nu1, lay.nu1] = 2.0 * weights.w1 * np.eye(n_eq)
        P[lay.nu2, lay.nu2] = 2.0 * weights.w2 * np.eye(n_ineq)
        self.manipulability = 0.0
        """√det(JJᵀ) of the last build"""
        C = np.zeros((n_ineq + n_eq, N))
        self.G, self.A = C[:n_ineq], C[n_ineq:]
        self.G[:, lay.nu2] = -np.eye(n_ineq)
        self.A[:, lay.nu1] = np.eye(n_eq)
        upper = np.concatenate(
            (np.zeros(n), np.full(n_eq + n_ineq, np.inf), np.zeros(n_ineq + n_eq))
        )
        lower = np.concatenate(
            (
                np.zeros(n),
                np.full(n_eq, -np.inf),
                np.zeros(n_ineq),
                np.full(n_ineq, -1e30),
                np.zeros(n_eq),
            )
        )
        self.ub, self.h, self.b = upper[:N], upper[N : N + n_ineq], upper[N + n_ineq :]
        self.lb, self._lower_b = lower[:N], lower[N + n_ineq :]
        pb = StackedProblem(P, np.zeros(N), self.G, self.h, self.A, self.b, self.lb, self.ub)
        pb.C, pb.upper, pb.lower = C, upper, lower
        pb.sense = np.zeros(N + n_ineq + n_eq, dtype=np.intc)
        pb.sense[N + n_ineq :] = 5
        self.problem = pb
        self.q = pb.q

    def build(
        self, state: ArmState, ref: Reference, other: ArmState | None = None
    ) -> StackedProblem:
        """The QP for one arm at one instant.

        qpsolvers minimises ½xᵀPx + qᵀx, so P carries twice the report's quadratic weights.
        """
        w = self.weights
        lay = self.layout
        n = lay.n
        # η₃ = −√det(JJᵀ): minimising ∂η₃/∂θᵀθ̇ moves towards higher manipulability
        self.manipulability, grad = manipulability_and_gradient(state.J)
        self.q[:n] = -w.manipulability * grad
        A, b, G, h = self.A, self.b, self.G, self.h
        row = 0
        for task in self.tasks:
            r = task.rows(state, ref)
            m = task.dim
            A[row : row + m, :n] = r.jacobian
            b[row : row + m] = r.target
            row += m
        self._lower_b[:] = b
        # ∂η₂/∂θᵀθ̇ + ν₂ ≥ −k₂(η₂ − b₂)  ⇔  −∂η₂/∂θᵀθ̇ − ν₂ ≤ k₂(η₂ − b₂)
        row = 0
        for lim in self.limits:
            r = lim.rows(state, other)
            m = lim.dim
            G[row : row + m, :n] = -r.jacobian
            h[row : row + m] = w.k2 * (r.value - r.bound)
            row += m
        vmax = w.velocity_scale * state.dq_max
        self.lb[:n] = -vmax
        self.ub[:n] = vmax
        return self.problem


def build_qp(
    tasks: list[Task],
    limits: list[Limit],
    state: ArmState,
    ref: Reference,
    weights: Weights,
    other: ArmState | None = None,
) -> tuple[qpsolvers.Problem, QPLayout]:
    """The QP of §III-B for one arm at one instant, as a fresh problem (pure: same inputs,
    same problem). The controller keeps one :class:`QPBuilder` and reuses its buffers."""
    builder = QPBuilder(tasks, limits, weights, state.q.size)
    return builder.build(state, ref, other), builder.layout
