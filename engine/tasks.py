"""The equality tasks of the report's QP (§III-B), one small class each (in the style of mink).

A task η₁ gives its error and its Jacobian ∂η₁/∂θ; the QP asks

    ∂η₁/∂θᵀ θ̇ + ν₁ = −k₁ η₁ + feed-forward,

with ν₁ the task's slack. Its target (a :class:`~engine.kinematics.Reference`) is set from
outside before each build; its gain k₁ is read from the controller's parameters at build time,
so an edit changes a number, not an object. Nothing here touches DART.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import ArmState, Reference
from .params import ControllerParams
from .rotations import normal_error


@dataclass
class TaskRows:
    """``jacobian`` θ̇ + ν₁ = ``target``."""

    jacobian: np.ndarray
    target: np.ndarray


class Task:
    """An equality task η₁ → 0 with its own slack ν₁ (``dim`` rows)."""

    dim: int = 0

    def __init__(self) -> None:
        self.reference: Reference | None = None

    def set_target(self, reference: Reference) -> None:
        self.reference = reference

    def gain(self, params: ControllerParams) -> float:
        """k₁ [1/s] of this task."""
        raise NotImplementedError

    def braking(self, params: ControllerParams) -> float | None:
        """Acceleration the correction of this task's error may ask for [its unit/s²], when
        the arm's acceleration limits apply (``controller.limits == 'robot'``); None: the
        report's −k₁η₁ as it stands."""
        return None

    def correction(self, state: ArmState, params: ControllerParams) -> np.ndarray:
        """−k₁ η₁, or, under the arm's limits, −k η₁ with k = min(k₁, √(2 a/‖η₁‖)): the
        error still falls at rate k₁ near the target, but a large one is closed no faster
        than an arm with acceleration a can stop at it (the square-root law), so that the
        acceleration limits never turn the correction into an overshoot."""
        e = self.error(state)
        k = self.gain(params)
        a = self.braking(params) if params.limits == "robot" else None
        if a is not None:
            size = float(np.sqrt(e @ e))
            if size > 0.0:
                k = min(k, float(np.sqrt(2.0 * a / size)))
        return -k * e

    def error(self, state: ArmState) -> np.ndarray:
        """η₁ (``dim``)."""
        raise NotImplementedError

    def jacobian(self, state: ArmState) -> np.ndarray:
        """∂η₁/∂θ (``dim`` × n)."""
        raise NotImplementedError

    def feed_forward(self, state: ArmState) -> np.ndarray:
        """The reference's own rate of change of η₁, added to −k₁η₁ (``dim``)."""
        return np.zeros(self.dim)

    def rows(self, state: ArmState, params: ControllerParams) -> TaskRows:
        target = self.feed_forward(state) + self.correction(state, params)
        return TaskRows(self.jacobian(state), target)


class PositionTask(Task):
    """Blade centre to the reference: η₁ = p − p_ref, so J_v θ̇ + ν₁ = v_ref − k₁ (p − p_ref)."""

    dim = 3

    def gain(self, params: ControllerParams) -> float:
        return params.k1

    def braking(self, params: ControllerParams) -> float | None:
        return params.correction_acceleration

    def error(self, state: ArmState) -> np.ndarray:
        return state.p_racket - self.reference.p

    def jacobian(self, state: ArmState) -> np.ndarray:
        return state.J[:3]

    def feed_forward(self, state: ArmState) -> np.ndarray:
        return self.reference.v


class NormalTask(Task):
    """Blade normal to the reference normal, by the unit-quaternion error.

    ε = vector part of the shortest rotation from n to n_ref (it lies in the blade plane), and
    η₁ = −2 B ε with B = [u; v] the blade plane's axes: the rotation, in the blade plane, that
    the normal still has to make. Its Jacobian at η₁ = 0 is B J_ω, so the two rows are
    B J_ω θ̇ + ν₁ = B (ω_ref + 2 k₁ ε). Spin about the normal is left free.
    """

    dim = 2

    def gain(self, params: ControllerParams) -> float:
        return params.k1_orientation

    def braking(self, params: ControllerParams) -> float | None:
        return params.correction_angular_acceleration

    @staticmethod
    def _blade_axes(state: ArmState) -> np.ndarray:
        return state.R_racket[:, :2].T  # u, v (world frame), 2×3

    def error(self, state: ArmState) -> np.ndarray:
        return -2.0 * (self._blade_axes(state) @ normal_error(state.normal, self.reference.n))

    def jacobian(self, state: ArmState) -> np.ndarray:
        return self._blade_axes(state) @ state.J[3:]

    def feed_forward(self, state: ArmState) -> np.ndarray:
        return self._blade_axes(state) @ self.reference.omega

    def rows(self, state: ArmState, params: ControllerParams) -> TaskRows:
        if params.limits == "robot":
            return super().rows(state, params)
        # the report's form, in one product: B (ω_ref + 2 k₁ ε)
        B = self._blade_axes(state)
        eps = normal_error(state.normal, self.reference.n)
        return TaskRows(B @ state.J[3:], B @ (self.reference.omega + 2.0 * self.gain(params) * eps))
