"""The inequality tasks of the report's QP (§III-B), one small class each (in the style of mink).

A limit η₂ ≥ b₂ gives its value, its bound and its Jacobian; the QP asks

    ∂η₂/∂θᵀ θ̇ + ν₂ ≥ −k₂ (η₂ − b₂),   ν₂ ≥ 0,

one slack per row, with k₂ and every b₂ read from the controller's parameters at build time.
A limit that does not apply returns None (no rows). Joint velocity limits are not a limit
class: they are the QP's hard bounds. Nothing here touches DART.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import ArmState
from .params import ControllerParams


@dataclass
class LimitRows:
    """``jacobian`` θ̇ + ν₂ ≥ −k₂ (``value`` − ``bound``).

    Under the arm's acceleration limits (``controller.limits == 'robot'``) the approach rate
    is also capped by what the arm can brake, ``brake`` per row:
    ``jacobian`` θ̇ + ν₂ ≥ −min(k₂ (η₂ − b₂), √(2 ``brake`` (η₂ − b₂))) while η₂ > b₂."""

    jacobian: np.ndarray
    value: np.ndarray
    bound: np.ndarray
    brake: np.ndarray | float | None = None
    """deceleration available along the row [its unit/s²]; None: the k₂ form only"""

    def approach_rate(self, k2: float, braking: bool) -> np.ndarray:
        """The right-hand side's magnitude: the fastest allowed approach to the bound."""
        gap = self.value - self.bound
        rate = k2 * gap
        if braking and self.brake is not None:
            rate = np.where(
                gap > 0.0, np.minimum(rate, np.sqrt(2.0 * self.brake * np.maximum(gap, 0.0))), rate
            )
        return rate


class Limit:
    """An inequality task η₂ ≥ b₂ with a slack per row."""

    def rows(
        self, state: ArmState, other: ArmState | None, params: ControllerParams
    ) -> LimitRows | None:
        raise NotImplementedError


class JointLimits(Limit):
    """θ − θ_min ≥ margin and θ_max − θ ≥ margin for every joint (2n rows)."""

    def __init__(self, n: int) -> None:
        self._jac = np.vstack((np.eye(n), -np.eye(n)))

    def rows(self, state: ArmState, other: ArmState | None, params: ControllerParams) -> LimitRows:
        value = np.concatenate((state.q - state.q_min, state.q_max - state.q))
        brake = np.tile(params.braking * state.ddq_max, 2)
        return LimitRows(self._jac, value, np.full(value.size, params.joint_margin_rad), brake)


class Separation(Limit):
    """The smallest distance between this arm's blade and wrist spheres and the other arm's,
    minus their radii, stays above b₂ (one row, for the closest pair). The other arm is taken
    as fixed over the tick; with no other arm there is nothing to keep apart."""

    def __init__(self, blade_radius: float) -> None:
        self.blade_radius = blade_radius

    def rows(
        self, state: ArmState, other: ArmState | None, params: ControllerParams
    ) -> LimitRows | None:
        if other is None:
            return None
        radii = (self.blade_radius, params.wrist_radius_m)
        mine = (state.p_racket.tolist(), state.p_wrist.tolist())
        theirs = (other.p_racket.tolist(), other.p_wrist.tolist())
        best = (math.inf, 0, 0, 1.0)
        for i in range(2):
            for j in range(2):
                centre = math.dist(mine[i], theirs[j])
                gap = centre - (radii[i] + radii[j])
                if gap < best[0]:
                    best = (gap, i, j, centre)
        gap, i, j, centre = best
        u = (np.array(mine[i]) - np.array(theirs[j])) / max(centre, 1e-9)
        jac = (u @ (state.J[:3] if i == 0 else state.point_jacobian(state.p_wrist)))[None, :]
        return LimitRows(
            jac, np.array([gap]), np.array([params.separation_m]), params.cartesian_braking
        )


class BladeHeight(Limit):
    """The blade centre stays above a height: p_z ≥ z_min (one row)."""

    def rows(self, state: ArmState, other: ArmState | None, params: ControllerParams) -> LimitRows:
        return LimitRows(
            state.J[2:3],
            state.p_racket[2:3],
            np.array([params.racket_z_min_m]),
            params.cartesian_braking,
        )


# ----------------------------------------------------------------------------------------------
# Hard bounds on this tick's command: what the real arm can do
# ----------------------------------------------------------------------------------------------


@dataclass
class CommandHistory:
    """What an arm was last commanded: the rate limits are relative to it."""

    u: np.ndarray
    """the last joint velocity command [rad/s]"""
    a: np.ndarray
    """the last commanded joint acceleration, (u − u_before)/dt [rad/s²]"""
    dt: float
    """the control period [s]"""

    @classmethod
    def at_rest(cls, n: int, dt: float) -> CommandHistory:
        return cls(np.zeros(n), np.zeros(n), dt)


@dataclass
class Bounds:
    """lower ≤ θ̇ ≤ upper, per joint."""

    lower: np.ndarray
    upper: np.ndarray


class VelocityLimit:
    """|θ̇| ≤ s · θ̇_max: the joint velocity limits (s: ``velocity_scale``)."""

    def bounds(self, state: ArmState, params: ControllerParams) -> Bounds:
        v = params.velocity_scale * state.dq_max
        return Bounds(-v, v)


class PositionBraking:
    """A joint moving towards a position limit must still be able to stop before it with a
    fraction b (``braking``) of its acceleration limit: θ̇ ≤ √(2 b a_max (θ_max − θ)) and
    θ̇ ≥ −√(2 b a_max (θ − θ_min)); past a limit, the bound asks to move back."""

    def bounds(self, state: ArmState, params: ControllerParams) -> Bounds:
        a = 2.0 * params.braking * state.ddq_max
        up = state.q_max - state.q
        down = state.q - state.q_min
        upper = np.sign(up) * np.sqrt(a * np.abs(up))
        lower = -np.sign(down) * np.sqrt(a * np.abs(down))
        return Bounds(lower, upper)


class AccelerationLimit:
    """|θ̇ − u| ≤ a_max dt against the last command u, and, so that the jerk limit can always
    bring the acceleration back to zero before a velocity bound v± is passed (libfranka's
    rule), (θ̇ − u)/dt ≤ (j_max/a_max)(v⁺ − u) and ≥ (j_max/a_max)(v⁻ − u)."""

    def bounds(self, state: ArmState, last: CommandHistory, envelope: Bounds) -> Bounds:
        a_max, j_max = state.ddq_max, state.dddq_max
        rate = np.minimum(j_max / a_max, 1.0 / last.dt)  # never past v± within one tick
        a_hi = np.minimum(a_max, rate * (envelope.upper - last.u))
        a_lo = np.maximum(-a_max, rate * (envelope.lower - last.u))
        return Bounds(last.u + a_lo * last.dt, last.u + a_hi * last.dt)


class JerkLimit:
    """|(θ̇ − u)/dt − a| ≤ j_max dt against the last command u and its acceleration a."""

    def bounds(self, state: ArmState, last: CommandHistory) -> Bounds:
        step = state.dddq_max * last.dt
        return Bounds(last.u + (last.a - step) * last.dt, last.u + (last.a + step) * last.dt)


def command_bounds(
    state: ArmState, last: CommandHistory, params: ControllerParams
) -> tuple[Bounds, np.ndarray]:
    """This tick's hard bounds on θ̇ and which joints had to fall back.

    With ``params.limits == 'velocity'`` only the velocity limits apply. Otherwise the
    bounds are the intersection of the acceleration and jerk limits, the acceleration limit
    braking for the tightest of the velocity limits and the position braking. Should that
    intersection be empty for a joint (a position limit approached too fast), the joint falls
    back to the acceleration, within its acceleration and jerk limits, that brakes the
    hardest towards its velocity envelope: the limits of the real arm still hold."""
    velocity = VelocityLimit().bounds(state, params)
    if params.limits == "velocity":
        return velocity, np.zeros(state.q.size, dtype=bool)
    braking = PositionBraking().bounds(state, params)
    envelope = Bounds(
        np.maximum(velocity.lower, braking.lower), np.minimum(velocity.upper, braking.upper)
    )
    accel = AccelerationLimit().bounds(state, last, envelope)
    jerk = JerkLimit().bounds(state, last)
    lower = np.maximum(accel.lower, jerk.lower)
    upper = np.minimum(accel.upper, jerk.upper)
    fallback = lower > upper
    if fallback.any():
        # the physical box (acceleration and jerk limits) is never empty: |a| ≤ a_max held
        a_max, dt = state.ddq_max, last.dt
        box_lo = np.maximum(jerk.lower, last.u - a_max * dt)
        box_hi = np.minimum(jerk.upper, last.u + a_max * dt)
        # brake towards the envelope: the end of the box nearest to what the envelope asks
        target = np.where(accel.upper < jerk.lower, box_lo, box_hi)
        lower = np.where(fallback, target, lower)
        upper = np.where(fallback, target, upper)
    return Bounds(lower, upper), fallback
