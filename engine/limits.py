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
    """``jacobian`` θ̇ + ν₂ ≥ −k₂ (``value`` − ``bound``)."""

    jacobian: np.ndarray
    value: np.ndarray
    bound: np.ndarray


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
        return LimitRows(self._jac, value, np.full(value.size, params.joint_margin_rad))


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
        return LimitRows(jac, np.array([gap]), np.array([params.separation_m]))


class BladeHeight(Limit):
    """The blade centre stays above a height: p_z ≥ z_min (one row)."""

    def rows(self, state: ArmState, other: ArmState | None, params: ControllerParams) -> LimitRows:
        return LimitRows(state.J[2:3], state.p_racket[2:3], np.array([params.racket_z_min_m]))
