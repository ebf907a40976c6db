"""Counting what happened: hits (matched to their plans), drops, impact and landing errors,
hit intervals, flight times, timings.

Memory is flat for a run of any length: counters run, recent events sit in ring buffers, and
every distribution is a :class:`~engine.stats.Reservoir` (exact until it holds 100 000
samples, a uniform sample after that).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np

from .params import MetricsParams
from .pattern import other
from .planner import HitPlan, Planner
from .stats import Reservoir

RECENT = 256
"""hits and drops kept as events (the counters cover the whole run)"""
TOLERANCE = 1e-6
"""a value counts as over its limit when it exceeds it by more than this fraction"""


@dataclass(frozen=True)
class HitEvent:
    t: float
    arm: int
    ball: int
    position: tuple[float, float, float]
    """ball centre at the contact [m]"""
    error: float | None
    """distance from the planned ball centre at impact [m] (None if the racket had no plan)"""
    landing: float | None = None
    """horizontal distance from where the previous throw of this ball was aimed [m]"""


def _ms(x: float | None) -> float | None:
    return round(x * 1000, 3) if x is not None else None


def _us(x: float | None) -> float | None:
    return round(x / 1000, 2) if x is not None else None


def _round(x: float | None, digits: int) -> float | None:
    return round(x, digits) if x is not None else None


@numba.njit(cache=True)
def _motion_ratios(v, last_v, last_a, dt, v_max, a_max, j_max, a_out):
    """Largest |v|/v_max, |a|/a_max, |j|/j_max over the joints, with a = Δv/dt, j = Δa/dt
    (the acceleration is written to ``a_out``; compiled: it runs every tick)."""
    rv = 0.0
    ra = 0.0
    rj = 0.0
    for i in range(v.size):
        a = (v[i] - last_v[i]) / dt
        a_out[i] = a
        rv = max(rv, abs(v[i]) / v_max[i])
        ra = max(ra, abs(a) / a_max[i])
        rj = max(rj, abs((a - last_a[i]) / dt) / j_max[i])
    return rv, ra, rj


class LimitUsage:
    """How close a sequence of joint velocities came to the arm's limits: for velocity,
    acceleration, jerk (and torque, when measured), the fraction of control ticks in which
    some joint of either arm was over its limit, and the largest ratio to its limit."""

    KINDS = ("velocity", "acceleration", "jerk", "effort")

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.ticks = 0
        self.over = dict.fromkeys(self.KINDS, 0)
        self.peak = dict.fromkeys(self.KINDS, 0.0)
        self.seen = dict.fromkeys(self.KINDS, False)
        self._last: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        """per arm: the previous velocity and acceleration"""
        self._tick_over = dict.fromkeys(self.KINDS, False)
        self.latest: dict[int, dict[str, float]] = {}
        """per arm, this tick's largest ratio to its limit of each kind (for the plots)"""
        self._arm = 0

    def _ratio(self, kind: str, values: np.ndarray, limit: np.ndarray) -> None:
        self._record(kind, float(np.max(np.abs(values) / limit)))

    def _record(self, kind: str, r: float) -> None:
        self.latest.setdefault(self._arm, {})[kind] = r
        self.seen[kind] = True
        if r > self.peak[kind]:
            self.peak[kind] = r
        if r > 1.0 + TOLERANCE:
            self._tick_over[kind] = True

    def motion(self, arm: int, v: np.ndarray, v_max, a_max, j_max) -> None:
        """Joint velocities of ``arm`` this tick (the first after a reset starts at rest)."""
        self._arm = arm
        last = self._last.get(arm)
        last_v, last_a = last if last is not None else (np.zeros_like(v), np.zeros_like(v))
        a = np.empty_like(v)
        rv, ra, rj = _motion_ratios(v, last_v, last_a, self.dt, v_max, a_max, j_max, a)
        self._record("velocity", rv)
        self._record("acceleration", ra)
        self._record("jerk", rj)
        self._last[arm] = (v.copy(), a)

    def effort(self, arm: int, tau: np.ndarray, tau_max) -> None:
        """Joint torques of ``arm`` this tick (the loop's demand, before clipping)."""
        self._arm = arm
        self._ratio("effort", tau, tau_max)

    def end_tick(self) -> None:
        self.ticks += 1
        for kind, over in self._tick_over.items():
            if over:
                self.over[kind] += 1
                self._tick_over[kind] = False

    def summary(self) -> dict:
        return {
            kind: {
                "over_fraction": round(self.over[kind] / self.ticks, 6) if self.ticks else 0.0,
                "peak_ratio": round(self.peak[kind], 4),
            }
            if self.seen[kind]
            else None
            for kind in self.KINDS
        }


class Metrics:
    def __init__(self, params: MetricsParams, *, dt: float = 0.001) -> None:
        self.params = params
        self.hits = 0
        self.hits_per_arm = [0, 0]
        self.drops = 0
        self.first_drop: float | None = None
        self.consecutive = 0
        self.max_consecutive = 0
        self.qp_failures = 0
        self.ticks = 0
        self.recent_hits: deque[HitEvent] = deque(maxlen=RECENT)
        self.recent_drops: deque[float] = deque(maxlen=RECENT)
        self.last_impact_error_mm: float | None = None
        self.tick_ns = Reservoir(seed=1)
        self.control_ns = Reservoir(seed=2)
        self.qp_ns = Reservoir(seed=3)
        self.impact_errors = Reservoir(seed=4)
        self.landing_errors = Reservoir(seed=5)
        self.hit_intervals = Reservoir(seed=6)
        """per racket, between its own consecutive hits [s]"""
        self.flight_times = Reservoir(seed=7)
        """from one racket's hit of a ball to the other's [s]"""
        self.planned_flight_times = Reservoir(seed=8)
        self._last_contact: dict[int, float] = {}
        """per ball, the time of its last racket contact [s]"""
        self._last_hit_t = [-math.inf, -math.inf]
        self._last_hit_of_ball: dict[int, HitEvent] = {}
        self._aimed: dict[int, tuple[int, np.ndarray]] = {}
        """per ball: the racket its last throw was aimed at, and the point"""
        self.commanded = LimitUsage(dt)
        """the joint velocity commands against the arms' limits"""
        self.measured = LimitUsage(dt)
        """the joints' measured motion and torques (torque-driven world only)"""
        self.limit_fallbacks = 0
        """control ticks in which some joint could not meet every limit and braked"""

    def configure(self, params: MetricsParams) -> None:
        self.params = params

    # -- events --------------------------------------------------------------------------------

    def racket_contacts(
        self, t: float, contacts: Iterable[tuple[int, int, np.ndarray]], planner: Planner
    ) -> None:
        """Count the hits among this step's racket contacts, given as (ball, racket, ball
        centre [m]): a ball touching a racket again within ``hit_debounce_s`` is the same hit.
        Each hit is compared with the racket's plan for that time."""
        for ball, arm, centre in contacts:
            fresh = t - self._last_contact.get(ball, -math.inf) > self.params.hit_debounce_s
            self._last_contact[ball] = t
            if not fresh:
                continue
            plan = planner.plan_at(arm, t, self.params.plan_match_window_s)
            self._hit(t, arm, ball, np.array(centre, dtype=float), plan)

    def _hit(self, t: float, arm: int, ball: int, pos: np.ndarray, plan: HitPlan | None) -> None:
        error = float(np.linalg.norm(pos - plan.ball_hit)) if plan is not None else None
        self.last_impact_error_mm = error * 1000 if error is not None else None
        landing = None
        aimed = self._aimed.pop(ball, None)
        if aimed is not None and aimed[0] == arm:
            landing = float(np.hypot(*(pos[:2] - aimed[1][:2])))
        if plan is not None:
            self._aimed[ball] = (other(arm), plan.target)
        event = HitEvent(t, arm, ball, tuple(float(x) for x in pos), error, landing)
        self.recent_hits.append(event)
        self.hits += 1
        self.hits_per_arm[arm] += 1
        self.consecutive += 1
        self.max_consecutive = max(self.max_consecutive, self.consecutive)
        if error is not None:
            self.impact_errors.add(error)
        if landing is not None:
            self.landing_errors.add(landing)
        if self._last_hit_t[arm] > -math.inf:
            self.hit_intervals.add(t - self._last_hit_t[arm])
        self._last_hit_t[arm] = t
        prev = self._last_hit_of_ball.get(ball)
        if prev is not None and prev.arm != arm:
            self.flight_times.add(t - prev.t)
        self._last_hit_of_ball[ball] = event

    def drop(self, t: float, ball: int) -> None:
        self.drops += 1
        if self.first_drop is None:
            self.first_drop = t
        self.recent_drops.append(t)
        self.consecutive = 0
        self._aimed.pop(ball, None)

    def plans_completed(self, plans: Iterable[HitPlan]) -> None:
        for plan in plans:
            self.planned_flight_times.add(plan.flight_time)

    def tick(self, tick_ns: int, control_ns: int) -> None:
        self.ticks += 1
        self.tick_ns.add(tick_ns)
        self.control_ns.add(control_ns)

    def qp(self, seconds: float, found: bool, fallbacks: int = 0) -> None:
        self.qp_ns.add(seconds * 1e9)
        if not found:
            self.qp_failures += 1
        if fallbacks:
            self.limit_fallbacks += 1

    # -- the run's numbers ---------------------------------------------------------------------

    def summary(self, *, balls: int, sim_time: float, wall_time: float) -> dict:
        def timing(r: Reservoir) -> dict:
            return {"median": _us(r.median()), "p99": _us(r.percentile(99))}

        F = self.flight_times.median()
        return {
            "balls": balls,
            "sim_time_s": round(sim_time, 6),
            "wall_time_s": round(wall_time, 3),
            "real_time_factor": round(sim_time / wall_time, 3) if wall_time > 0 else None,
            "hits": self.hits,
            "hits_per_arm": list(self.hits_per_arm),
            "drops": self.drops,
            "first_drop_s": _round(self.first_drop, 4),
            "max_consecutive_hits": self.max_consecutive,
            "tick_us": timing(self.tick_ns),
            "control_us": timing(self.control_ns),
            "qp_us": timing(self.qp_ns),
            "qp_failures": self.qp_failures,
            "limits": self.commanded.summary(),
            "limits_measured": self.measured.summary() if self.measured.ticks else None,
            "limit_fallbacks": self.limit_fallbacks,
            "impact_error_mm": {
                "median": _ms(self.impact_errors.median()),
                "p95": _ms(self.impact_errors.percentile(95)),
            },
            "landing_error_mm": {
                "median": _ms(self.landing_errors.median()),
                "p95": _ms(self.landing_errors.percentile(95)),
            },
            "hit_interval_s": {
                "median": _round(self.hit_intervals.median(), 4),
                # Shannon's juggling theorem with zero dwell, F·H = V·N: with H = 2 rackets
                # each one hits every 2F/N (F: the measured flight time)
                "shannon": round(2.0 * F / max(balls, 1), 4) if F is not None else None,
            },
            "flight_time_s": {
                "median": _round(F, 4),
                "planned": _round(self.planned_flight_times.median(), 4),
            },
        }
