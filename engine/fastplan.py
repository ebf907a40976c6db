"""Compiled kernels of the planner's per-frame work (`engine.planner`).

The planner re-plans at every camera frame: for each ball where it comes down at each racket
and which racket takes it, and for each throw it plans the timing room and the clearance from
the other balls of each candidate flight time (17 by default), then the throw's velocity, the
racket's normal and speed, and whether the racket can get there. In numpy that is many calls
on arrays of three numbers, each costing far more in overhead than in arithmetic; these
kernels do the same floating-point operations in the same order (norms as numpy's, √ of
BLAS's dot), so the plans are bit-identical. The flight formulas themselves are eq. (1)'s, in
`engine.flight`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .flight import GRAVITY, closest_approach, descent_time, propagate, throw_velocities
from .impact import norm, normal_eq4, normal_exact, racket_normal_speed
from .kinematics import _joint_acceleration_ratio  # the kernel of joint_acceleration_ratio
from .trajectory import _peaks, rest_to_rest_time, segment_block, state_at


@numba.njit(cache=True)
def arrival(
    p: np.ndarray, v: np.ndarray, heights: np.ndarray, points: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, int, float]:
    """Where the ball at (``p``, ``v``) descends through the impact heights of a racket's
    nominal ``points`` (k, 3), at the one nearest horizontally to where it comes down:
    (time from now [s], position, velocity, index of the point, horizontal distance [m]).
    ``heights`` are the distinct heights of the points, ascending; the index is −1 if the ball
    descends through none of them. Ties go to the lower height, then to the lower index.
    Where it comes down is :func:`propagate`'s, written out for x and y (no arrays per
    height)."""
    best_dt, best_k, best_dist = 0.0, -1, math.inf
    for z in heights:
        dt = descent_time(p, v, z)
        if dt is None:
            continue
        qx = p[0] + v[0] * dt + 0.5 * GRAVITY[0] * dt * dt
        qy = p[1] + v[1] * dt + 0.5 * GRAVITY[1] * dt * dt
        for k in range(points.shape[0]):
            if points[k, 2] != z:
                continue
            dx, dy = points[k, 0] - qx, points[k, 1] - qy
            dist = math.sqrt(dx * dx + dy * dy)
            if best_k < 0 or dist < best_dist:
                best_dt, best_k, best_dist = dt, k, dist
    if best_k < 0:
        return 0.0, p, v, -1, math.inf
    q, u = propagate(p, v, best_dt)
    return best_dt, q, u, best_k, best_dist


@numba.njit(cache=True)
def arrivals(
    p: np.ndarray,
    v: np.ndarray,
    owner: np.ndarray,
    heights0: np.ndarray,
    points0: np.ndarray,
    heights1: np.ndarray,
    points1: np.ndarray,
    reach: float,
    hysteresis: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The racket each ball (at ``p[i]``, ``v[i]``; last given to racket ``owner[i]``, −1:
    none) comes down at, as `Planner.predict_arrivals` chooses it: the nearer of its
    :func:`arrival` at each racket within ``reach`` of a nominal point (racket 0 on a tie),
    the owner's while it is no more than ``hysteresis`` farther. Per ball, as two arrays (one
    array returned costs less than one per quantity): (racket, −1 if none; index of the
    point) and (time from now [s]; position (3); velocity (3); distance [m])."""
    n = p.shape[0]
    choice = np.full((n, 2), -1, dtype=np.int64)
    numbers = np.zeros((n, 8))
    for i in range(n):
        a0 = arrival(p[i], v[i], heights0, points0)
        a1 = arrival(p[i], v[i], heights1, points1)
        ok0 = a0[3] >= 0 and a0[4] <= reach
        ok1 = a1[3] >= 0 and a1[4] <= reach
        if not (ok0 or ok1):
            continue
        best = 1 if ok1 and (not ok0 or a1[4] < a0[4]) else 0
        d_best = a1[4] if best == 1 else a0[4]
        if owner[i] == 0 and ok0 and a0[4] <= d_best + hysteresis:
            best = 0  # the same racket while the ball is about as near the other
        elif owner[i] == 1 and ok1 and a1[4] <= d_best + hysteresis:
            best = 1
        a = a1 if best == 1 else a0
        choice[i, 0], choice[i, 1] = best, a[3]
        numbers[i, 0], numbers[i, 1:4], numbers[i, 4:7], numbers[i, 7] = a[0], a[1], a[2], a[4]
    return choice, numbers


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
    until = np.empty(k)
    for s in range(seg_track.size):
        if seg_track[s] == track or seg_until[s] <= t_hit:
            continue
        for i in range(k):
            until[i] = min(arrive[i], seg_until[s])
        d = closest_approach(p_hit, v_out, t_hit, seg_p[s], seg_v[s], seg_t[s], t_hit, until)
        for i in range(k):
            clear[i] = min(clear[i], d[i])
    return room, clear


@numba.njit(cache=True)
def move_time(
    p_from: np.ndarray, p_to: np.ndarray, swing_time: float, v_max: float, a_max: float
) -> float:
    """`engine.pattern.move_time` with the speed and acceleration ``v_max``, ``a_max``: the
    swing plus the shortest quintic rest-to-rest move."""
    return swing_time + rest_to_rest_time(norm(p_to - p_from), v_max, a_max)


@numba.njit(cache=True)
def flight_time(
    F: float,
    t_hit: float,
    p_hit: np.ndarray,
    target: np.ndarray,
    track: int,
    there: int,
    points_there: np.ndarray,
    arr_track: np.ndarray,
    arr_arm: np.ndarray,
    arr_t: np.ndarray,
    arr_p: np.ndarray,
    arr_lane: np.ndarray,
    seg_track: np.ndarray,
    seg_p: np.ndarray,
    seg_v: np.ndarray,
    seg_t: np.ndarray,
    seg_until: np.ndarray,
    f_prev: float,
    adjust: float,
    offsets: np.ndarray,
    min_flight_time: float,
    gap: float,
    margin: float,
    swing_time: float,
    v_max: float,
    a_max: float,
) -> float:
    """`Planner._choose_flight_time` for the throw of ball ``track`` from ``p_hit`` at
    ``t_hit`` to ``target`` at racket ``there`` (nominal points ``points_there``), nominal
    flight time ``F``: the arrivals as arrays (``arr_*``), the free-flight pieces as
    `FlightSegments`' arrays, the previous choice ``f_prev`` (NaN: none for this ball), the
    largest change ``adjust`` and the candidates' ``offsets`` from F (linspace(−adjust,
    adjust, grid))."""
    m = arr_t.size
    t_e = np.empty(m)
    need = np.empty(m)
    n = 0
    for j in range(m):
        if arr_track[j] == track:
            continue
        if arr_arm[j] == there:
            t_e[n] = arr_t[j]
            p_e = arr_p[j]
        else:
            t_e[n] = arr_t[j] + F
            p_e = points_there[arr_lane[j]]
        need[n] = move_time(p_e, target, swing_time, v_max, a_max) + margin
        n += 1
    if adjust <= 0.0 or not (n > 0 or np.any(seg_track != track)):
        return F
    t_e, need = t_e[:n], need[:n]
    if not math.isnan(f_prev) and abs(f_prev - F) <= adjust + 1e-9:
        room, clear = room_and_clearance(
            np.array([f_prev]), t_hit, p_hit, target, t_e, need, track,
            seg_track, seg_p, seg_v, seg_t, seg_until,
        )  # fmt: skip
        if room[0] >= 0.0 and clear[0] >= gap:
            return f_prev  # hysteresis: keep a choice that still works
    candidates = F + offsets
    candidates = candidates[candidates > min_flight_time]
    if candidates.size == 0:
        return F
    rooms, clears = room_and_clearance(
        candidates, t_hit, p_hit, target, t_e, need, track,
        seg_track, seg_p, seg_v, seg_t, seg_until,
    )  # fmt: skip
    # the first of the nearest to nominal that is ok; else the first clear one with the most
    # room; else the first that passes farthest (np.argmin / np.argmax take the first)
    best, best_i = math.inf, -1
    for i in range(candidates.size):
        if rooms[i] >= 0.0 and clears[i] >= gap and abs(candidates[i] - F) < best:
            best, best_i = abs(candidates[i] - F), i
    if best_i >= 0:
        return candidates[best_i]
    for i in range(candidates.size):
        if clears[i] >= gap and (best_i < 0 or rooms[i] > rooms[best_i]):
            best_i = i
    if best_i >= 0:
        return candidates[best_i]
    return candidates[np.argmax(clears)]


@numba.njit(cache=True)
def hit_numbers(
    F: float,
    p_hit: np.ndarray,
    v_in: np.ndarray,
    target: np.ndarray,
    nominal: np.ndarray,
    exact_law: bool,
    max_tilt: float,
    cos_tilt: float,
    sin_tilt: float,
    alpha: float,
    contact_offset: float,
    square: float,
) -> tuple[int, np.ndarray, np.ndarray, bool, float, np.ndarray]:
    """The rest of a hit plan once its flight time ``F`` is chosen (`Planner._plan_hit`):
    (status, v_out, normal, tilt limited, racket normal speed, blade centre at the impact):
    the throw as `flight.throw_velocity` has it, the normal by `impact.normal_exact` or
    `impact.normal_eq4` and its speed by `impact.racket_normal_speed` (called: eq. (3) and
    (4) have their one home there), the tilt limit as `rotations.rotate_towards` has it
    (``cos_tilt``, ``sin_tilt``: numpy's cos and sin of ``max_tilt``).

    ``square`` is 2.0, given at run time: F**square then calls libm's pow as Python's F**2
    does (LLVM would turn a constant 2.0 into F·F, which differs from pow in the last bit about
    once in a thousand). The status is 1 (and the rest undefined) when the normal's angle from
    the nominal direction is within 1e-12 rad of ``max_tilt``: numpy's arccos may round
    differently from libm's, so that rare case is left to the readable code; else 0."""
    v_out = (target - p_hit - 0.5 * GRAVITY * F**square) / F
    n = normal_exact(v_in, v_out) if exact_law else normal_eq4(v_in, v_out)
    # rotations.rotate_towards, its cross products written out as rotations.cross has them
    nominal = nominal / norm(nominal)
    c = min(max(np.dot(n, nominal), -1.0), 1.0)
    angle = math.acos(c)
    if abs(angle - max_tilt) < 1e-12:
        return 1, v_out, n, False, 0.0, p_hit
    limited = False
    if angle > max_tilt:
        limited = True
        axis = np.array(
            (
                nominal[1] * n[2] - nominal[2] * n[1],
                nominal[2] * n[0] - nominal[0] * n[2],
                nominal[0] * n[1] - nominal[1] * n[0],
            )
        )
        axis_norm = norm(axis)
        if axis_norm < 1e-9:
            n = nominal.copy()
        else:
            axis = axis / axis_norm
            side = np.array(
                (
                    axis[1] * nominal[2] - axis[2] * nominal[1],
                    axis[2] * nominal[0] - axis[0] * nominal[2],
                    axis[0] * nominal[1] - axis[1] * nominal[0],
                )
            )
            n = nominal * cos_tilt + side * sin_tilt
            n = n / norm(n)
    vn = racket_normal_speed(v_in, v_out, n, alpha)
    return 0, v_out, n, limited, vn, p_hit - contact_offset * n


@numba.njit(cache=True)
def approach_peaks(
    t: float,
    t0: float,
    t1: float,
    block: np.ndarray,
    t_hit: float,
    racket_hit: np.ndarray,
    v_normal: float,
    normal: np.ndarray,
) -> tuple[float, np.ndarray, float]:
    """``ArmPlanner.approach(t, plan).peaks()`` and the acceleration's norm: the largest
    speed, the acceleration of largest norm and that norm of the quintic from the reference at
    ``t`` (the position's segment in force, over [t0, t1] with ``block``) to the blade centre
    ``racket_hit`` moving at ``v_normal`` along ``normal`` at ``t_hit``."""
    p, v, a = state_at(t, t0, t1, block)
    T = max(t_hit - t, 1e-6)
    c = segment_block(T, p, v, a, racket_hit, v_normal * normal, np.zeros(3))
    speed, accel = _peaks(c[:6], (t + T) - t)  # Quintic.duration: t1 − t0 with t1 = t + T
    return speed, accel, norm(accel)


@numba.njit(cache=True)
def approach_fits(
    t: float,
    t0: float,
    t1: float,
    block: np.ndarray,
    t_hit: float,
    racket_hit: np.ndarray,
    v_normal: float,
    normal: np.ndarray,
    speed_limit: float,
    accel_limit: float,
    ratio_limit: float,
    J: np.ndarray,
    ddq_max: np.ndarray,
) -> bool:
    """`Planner._reachable`'s test of :func:`approach_peaks`' approach: its peak speed within
    ``speed_limit``, its largest acceleration within ``accel_limit`` and, given the arm's
    Jacobian ``J`` and joint acceleration limits ``ddq_max`` (``J`` empty: not known), within
    ``ratio_limit`` of them (`engine.kinematics.joint_acceleration_ratio`, only when the
    first two hold)."""
    speed, accel, accel_norm = approach_peaks(t, t0, t1, block, t_hit, racket_hit, v_normal, normal)
    if speed > speed_limit:
        return False
    if accel_norm > accel_limit:
        return False
    if J.size == 0:
        return True
    return _joint_acceleration_ratio(J, ddq_max, accel) <= ratio_limit
