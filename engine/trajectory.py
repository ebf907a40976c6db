"""Smooth reference motion: quintic polynomial segments with given position, velocity and
acceleration at both ends (the report's "timed" transitions, made continuous up to the
acceleration so that a real arm can follow them).

A segment re-planned from the state the previous one has reached (its position, velocity and
acceleration at that instant) joins it without a jump in any of them: the arm is never asked
for an infinite acceleration, however often the planner changes its mind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

_SAMPLES = np.linspace(0.0, 1.0, 33)


@numba.njit(cache=True)
def segment_block(T, p0, v0, a0, p1, v1, a1):
    """The quintic from (p0, v0, a0) to (p1, v1, a1) over T as one (12, d) block: c_0 … c_5,
    then the start's and the end's position, velocity and acceleration (compiled: it runs at
    every re-plan; one block is what :func:`state_at` reads)."""
    c = np.empty((12, p0.size))
    for i in range(p0.size):
        c0, c1, c2 = p0[i], v0[i], a0[i] / 2.0
        d = p1[i] - (c0 + c1 * T + c2 * T**2)
        e = v1[i] - (c1 + 2 * c2 * T)
        f = a1[i] - 2 * c2
        c[0, i], c[1, i], c[2, i] = c0, c1, c2
        c[3, i] = (10 * d - 4 * e * T + 0.5 * f * T**2) / T**3
        c[4, i] = (-15 * d + 7 * e * T - f * T**2) / T**4
        c[5, i] = (6 * d - 3 * e * T + 0.5 * f * T**2) / T**5
        c[6, i], c[7, i], c[8, i] = p0[i], v0[i], a0[i]
        c[9, i], c[10, i], c[11, i] = p1[i], v1[i], a1[i]
    return c


@numba.njit(cache=True)
def _evaluate(c, tau):
    """Position, velocity and acceleration at τ (Horner; compiled: it runs every tick)."""
    d = c.shape[1]
    p = np.empty(d)
    v = np.empty(d)
    a = np.empty(d)
    for i in range(d):
        p[i] = c[0, i] + tau * (
            c[1, i] + tau * (c[2, i] + tau * (c[3, i] + tau * (c[4, i] + tau * c[5, i])))
        )
        v[i] = c[1, i] + tau * (
            2 * c[2, i] + tau * (3 * c[3, i] + tau * (4 * c[4, i] + tau * 5 * c[5, i]))
        )
        a[i] = 2 * c[2, i] + tau * (6 * c[3, i] + tau * (12 * c[4, i] + tau * 20 * c[5, i]))
    return p, v, a


@numba.njit(cache=True)
def state_at(t, t0, t1, block):
    """Position, velocity and acceleration at ``t`` of the segment over [t0, t1] given by its
    ``block`` (:func:`segment_block`): before t0 its start, after t1 its end continued at
    constant velocity, between them the quintic (compiled: a racket's reference is read every
    tick)."""
    if t <= t0:
        return block[6].copy(), block[7].copy(), block[8].copy()
    if t >= t1:
        return block[9] + block[10] * (t - t1), block[10].copy(), np.zeros(block.shape[1])
    return _evaluate(block[:6], t - t0)


@numba.njit(cache=True)
def _rates(c, i, tau):
    """Coordinate ``i`` of :func:`_evaluate`'s velocity and acceleration at τ."""
    v = c[1, i] + tau * (
        2 * c[2, i] + tau * (3 * c[3, i] + tau * (4 * c[4, i] + tau * 5 * c[5, i]))
    )
    a = 2 * c[2, i] + tau * (6 * c[3, i] + tau * (12 * c[4, i] + tau * 20 * c[5, i]))
    return v, a


@numba.njit(cache=True)
def _peaks(coeffs, duration):
    """Largest ‖velocity‖ over a segment of ``duration`` [s] in ℝ³ and the acceleration of
    largest norm, at :data:`_SAMPLES` (compiled: the planner checks every candidate plan's
    approach at every frame; :func:`_evaluate`'s numbers, without an array per sample)."""
    speed = -1.0
    largest = -1.0
    accel = np.zeros(3)
    for s in _SAMPLES:
        tau = s * duration
        v0, a0 = _rates(coeffs, 0, tau)
        v1, a1 = _rates(coeffs, 1, tau)
        v2, a2 = _rates(coeffs, 2, tau)
        speed = max(speed, math.sqrt((v0 * v0 + v1 * v1) + v2 * v2))
        norm = math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)
        if norm > largest:
            largest = norm
            accel[0], accel[1], accel[2] = a0, a1, a2
    return speed, accel


@dataclass(frozen=True)
class State:
    """A point of a trajectory in ℝᵈ: position, velocity and acceleration."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @classmethod
    def at_rest(cls, p: np.ndarray) -> State:
        p = np.array(p, dtype=float)
        z = np.zeros(p.shape)
        return cls(p, z, z)


@dataclass(frozen=True)
class Quintic:
    """x(t) = Σ c_k τ^k over [t0, t1] (τ = t − t0), joining ``start`` to ``end``; before t0 it
    is ``start``, after t1 it continues from ``end`` at constant velocity."""

    t0: float
    t1: float
    block: np.ndarray
    """(12, d): c_0 … c_5, then the start's and the end's p, v, a (see :func:`segment_block`)"""

    @classmethod
    def between(cls, t0: float, t1: float, start: State, end: State) -> Quintic:
        T = max(t1 - t0, 1e-6)
        c = segment_block(T, start.p, start.v, start.a, end.p, end.v, end.a)
        return cls(t0, t0 + T, c)

    @property
    def coeffs(self) -> np.ndarray:
        """(6, d): c_0 … c_5"""
        return self.block[:6]

    @property
    def start(self) -> State:
        b = self.block
        return State(b[6], b[7], b[8])

    @property
    def end(self) -> State:
        b = self.block
        return State(b[9], b[10], b[11])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def at(self, t: float) -> State:
        return State(*state_at(t, self.t0, self.t1, self.block))

    def peaks(self) -> tuple[float, np.ndarray]:
        """Largest ‖velocity‖ over the segment, and the acceleration of largest norm (sampled
        finely)."""
        return _peaks(self.coeffs, self.duration)


@numba.njit(cache=True)
def rest_to_rest_time(distance: float, v_max: float, a_max: float) -> float:
    """Shortest duration [s] of a quintic rest-to-rest move over ``distance`` [m] whose peak
    speed stays within ``v_max`` and peak acceleration within ``a_max``: its peaks are
    15/8 d/T and 10/√3 d/T² (compiled, for the planner's kernels too)."""
    if distance <= 0.0:
        return 0.0
    by_speed = 15.0 / 8.0 * distance / v_max
    by_accel = math.sqrt(10.0 / math.sqrt(3.0) * distance / a_max)
    return by_accel if by_accel > by_speed else by_speed  # as Python's max(by_speed, by_accel)
