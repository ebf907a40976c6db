"""Flight model of a ball: the point mass under gravity of eq. (1).

    d/dt [b; ḃ] = [[0, I], [0, 0]] [b; ḃ] + [0; g]                                   (1)

Everything here is closed form: the discrete transition used by the Kalman filter, the state
after a time t, when a ball descends through a height, and the launch velocity of a throw.
Air drag is deliberately absent: it exists only in the world, never in the controller's model.

The pieces the planner and the observer evaluate many times per camera frame are compiled
(numba), also so that their compiled kernels can call them; they do the same floating-point
operations in the same order as the numpy code they replaced, so runs are unchanged.
"""

from __future__ import annotations

import math

import numba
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


@numba.njit(cache=True)
def propagate(p: np.ndarray, v: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and velocity [m/s] after ``t`` [s] of free flight (``v`` may be (k, 3):
    k velocities at once)."""
    return p + v * t + 0.5 * GRAVITY * t * t, v + GRAVITY * t


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def throw_velocities(p0: np.ndarray, p1: np.ndarray, flight_times: np.ndarray) -> np.ndarray:
    """:func:`throw_velocity` for k flight times at once: (k, 3) [m/s] (compiled, for the
    planner's candidate flight times; the square is f·f where the scalar one uses Python's
    ``**``, which may differ from it in the last bit)."""
    out = np.empty((flight_times.size, 3))
    for i in range(flight_times.size):
        f = flight_times[i]
        out[i] = (p1 - p0 - 0.5 * GRAVITY * (f * f)) / f
    return out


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


@numba.njit(cache=True)
def closest_approach(
    p1: np.ndarray,
    v1: np.ndarray,
    t1: float,
    p2: np.ndarray,
    v2: np.ndarray,
    t2: float,
    t_from: float,
    t_to: np.ndarray,
) -> np.ndarray:
    """Smallest distance [m] between two balls in free flight over [t_from, t_to]: ball i is
    at p_i with velocity v_i at time t_i. Both fall with the same g, so their relative motion
    is uniform, r(t) = r₀ + w (t − t_from), and the closest point has a closed form.

    ``v1`` is (k, 3) and ``t_to`` (k,): k candidate throws of ball 1 at once (compiled: the
    planner asks it for every candidate flight time against every other ball's path at every
    frame). The dot products are summed as numpy's einsum did, (x₀ + x₂) + x₁, and the norm
    left to right, so that the distances are bit-identical to the numpy version's; the states
    at ``t_from`` are :func:`propagate`'s, written out per coordinate (no temporary arrays)."""
    s1, s2 = t_from - t1, t_from - t2
    b2 = np.empty(3)
    u2 = np.empty(3)
    for j in range(3):
        b2[j] = p2[j] + v2[j] * s2 + 0.5 * GRAVITY[j] * s2 * s2
        u2[j] = v2[j] + GRAVITY[j] * s2
    d = np.empty(v1.shape[0])
    for i in range(v1.shape[0]):
        r0 = p1[0] + v1[i, 0] * s1 + 0.5 * GRAVITY[0] * s1 * s1 - b2[0]
        r1 = p1[1] + v1[i, 1] * s1 + 0.5 * GRAVITY[1] * s1 * s1 - b2[1]
        r2 = p1[2] + v1[i, 2] * s1 + 0.5 * GRAVITY[2] * s1 * s1 - b2[2]
        w0 = v1[i, 0] + GRAVITY[0] * s1 - u2[0]
        w1 = v1[i, 1] + GRAVITY[1] * s1 - u2[1]
        w2 = v1[i, 2] + GRAVITY[2] * s1 - u2[2]
        ww = (w0 * w0 + w2 * w2) + w1 * w1
        tau = 0.0
        if ww > 1e-12:
            tau = -((r0 * w0 + r2 * w2) + r1 * w1) / ww
        span = max(t_to[i] - t_from, 0.0)
        tau = min(max(tau, 0.0), span)
        q0, q1, q2 = r0 + w0 * tau, r1 + w1 * tau, r2 + w2 * tau
        d[i] = math.sqrt((q0 * q0 + q1 * q1) + q2 * q2)
    return d
