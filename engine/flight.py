"""Flight model of a ball: the point mass under gravity of eq. (1).

    d/dt [b; ḃ] = [[0, I], [0, 0]] [b; ḃ] + [0; g]                                   (1)

Everything here is closed form: the discrete transition used by the Kalman filter, the state
after a time t, when a ball descends through a height, and the launch velocity of a throw.
Air drag is deliberately absent: it exists only in the world, never in the controller's model.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])
G = 9.81


def discrete_model(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of (1) over ``dt`` [s]: x⁺ = F x + B g with x = (b, ḃ)."""
    F = np.eye(6)
    F[0:3, 3:6] = dt * np.eye(3)
    B = np.zeros((6, 3))
    B[0:3] = 0.5 * dt * dt * np.eye(3)
    B[3:6] = dt * np.eye(3)
    return F, B


def propagate(p: np.ndarray, v: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and velocity [m/s] after ``t`` [s] of free flight."""
    return p + v * t + 0.5 * GRAVITY * t * t, v + GRAVITY * t


def descent_time(p: np.ndarray, v: np.ndarray, z: float) -> float | None:
    """Time [s] from now until the ball *descends* through height ``z``, or None if never.

    Solves z = p_z + v_z t − g t²/2 for its later root. A ball already below ``z`` and falling
    gives None.
    """
    a, b, c = -0.5 * G, v[2], p[2] - z
    disc = b * b - 4 * a * c
    if disc < 0:
        return None
    t = (-b - math.sqrt(disc)) / (2 * a)  # later root since a < 0
    return t if t >= 0.0 else None


def throw_velocity(p0: np.ndarray, p1: np.ndarray, flight_time: float) -> np.ndarray:
    """Velocity [m/s] that carries a ball from ``p0`` to ``p1`` in ``flight_time`` [s]."""
    return (p1 - p0 - 0.5 * GRAVITY * flight_time**2) / flight_time


def apex_flight_time(p0: np.ndarray, p1: np.ndarray, apex_height: float) -> float:
    """Flight time [s] of the throw from ``p0`` to ``p1`` whose apex is ``apex_height`` [m]
    above the higher of the two points."""
    z_apex = max(p0[2], p1[2]) + apex_height
    return math.sqrt(2 * (z_apex - p0[2]) / G) + math.sqrt(2 * (z_apex - p1[2]) / G)


def apex_height(p: np.ndarray, v: np.ndarray) -> float:
    """Height [m] of the apex of the parabola through (p, v)."""
    return float(p[2] + max(v[2], 0.0) ** 2 / (2 * G))


def sample(p: np.ndarray, v: np.ndarray, duration: float, n: int) -> np.ndarray:
    """``n`` points of the parabola over the next ``duration`` [s] (for drawing)."""
    t = np.linspace(0.0, max(duration, 0.0), n)[:, None]
    return p + v * t + 0.5 * GRAVITY * t * t
