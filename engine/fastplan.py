"""Compiled kernels of the planner's per-frame work (`engine.planner`).

The planner re-plans at every camera frame: for each ball where it comes down at each racket,
and for each throw it plans the timing room and the clearance from the other balls of each
candidate flight time (17 by default). In numpy that is many calls on arrays of three
numbers, each costing far more in overhead than in arithmetic; these kernels do the same
floating-point operations in the same order, so the plans are bit-identical. The flight
formulas themselves are eq. (1)'s, in `engine.flight`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .flight import closest_approach, descent_time, propagate, throw_velocities


@numba.njit(cache=True)
def arrival(
    p: np.ndarray, v: np.ndarray, heights: np.ndarray, points: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, int, float]:
    """Where the ball at (``p``, ``v``) descends through the impact heights of a racket's
    nominal ``points`` (k, 3), at the one nearest horizontally to where it comes down:
    (time from now [s], position, velocity, index of the point, horizontal distance [m]).
    ``heights`` are the distinct heights of the points, ascending; the index is −1 if the ball
    descends through none of them. Ties go to the lower height, then to the lower index."""
    best = (0.0, p, v, -1, math.inf)
    for z in heights:
        dt = descent_time(p, v, z)
        if dt is None:
            continue
        q, u = propagate(p, v, dt)
        for k in range(points.shape[0]):
            if points[k, 2] != z:
                continue
            dx, dy = points[k, 0] - q[0], points[k, 1] - q[1]
            dist = math.sqrt(dx * dx + dy * dy)
            if best[3] < 0 or dist < best[4]:
                best = (dt, q, u, k, dist)
    return best


@numba.njit(cache=True)
def room_and_clearance(
    flight_times: np.ndarray,
    t_hit: float,
    p_hit: np.ndarray,
    target: np.ndarray,
    t_expected: np.ndarray,
    need: np.ndarray,
    track: int,
    seg_track: np.ndarray,
    seg_p: np.ndarray,
    seg_v: np.ndarray,
    seg_t: np.ndarray,
    seg_until: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(timing room [s], clearance [m]) of the throw from ``p_hit`` at ``t_hit`` to
    ``target`` for each of ``flight_times`` (see `Planner._choose_flight_time`).

    The room is the least, over the balls expected at the other racket at ``t_expected``, of
    |t_expected − arrival| − ``need``; the clearance the least distance from the paths of the
    other balls' free-flight pieces (ball ``seg_track`` at ``seg_p`` with ``seg_v`` at
    ``seg_t``, until ``seg_until``; those of ``track`` itself are skipped), each up to the
    throw's arrival or the piece's end. Both are +inf when there is nothing to compare with."""
    k = flight_times.size
    arrive = t_hit + flight_times
    room = np.full(k, np.inf)
    if t_expected.size:
        for i in range(k):
            r = np.inf
            for j in range(t_expected.size):
                r = min(r, abs(t_expected[j] - arrive[i]) - need[j])
            room[i] = r
    clear = np.full(k, np.inf)
    if not np.any(seg_track != track):
        return room, clear
    v_out = throw_velocities(p_hit, target, flight_times)
    for s in range(seg_track.size):
        if seg_track[s] == track or seg_until[s] <= t_hit:
            continue
        until = np.minimum(arrive, seg_until[s])
        d = closest_approach(p_hit, v_out, t_hit, seg_p[s], seg_v[s], seg_t[s], t_hit, until)
        clear = np.minimum(clear, d)
    return room, clear
