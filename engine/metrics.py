"""Counting what happened: hits, drops, impact errors, hit intervals, timings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class HitEvent:
    t: float
    arm: int
    ball: int
    position: np.ndarray
    """ball centre at the contact [m]"""
    error: float | None
    """distance from the planned ball centre at impact [m] (None if the racket had no plan)"""
    landing: float | None = None
    """horizontal distance from where the previous throw of this ball was aimed [m]"""


@dataclass
class Metrics:
    hits: list[HitEvent] = field(default_factory=list)
    drops: list[float] = field(default_factory=list)
    consecutive: int = 0
    max_consecutive: int = 0
    tick_ns: list[int] = field(default_factory=list)
    control_ns: list[int] = field(default_factory=list)
    qp_ns: list[int] = field(default_factory=list)
    qp_failures: int = 0
    ticks: int = 0

    def hit(self, event: HitEvent) -> None:
        self.hits.append(event)
        self.consecutive += 1
        self.max_consecutive = max(self.max_consecutive, self.consecutive)

    def drop(self, t: float) -> None:
        self.drops.append(t)
        self.consecutive = 0

    def hits_per_arm(self) -> list[int]:
        counts = [0, 0]
        for h in self.hits:
            counts[h.arm] += 1
        return counts

    def hit_intervals(self) -> list[float]:
        """Per racket, the times between its own consecutive hits [s]."""
        out: list[float] = []
        for arm in (0, 1):
            ts = [h.t for h in self.hits if h.arm == arm]
            out += list(np.diff(ts))
        return out

    def flight_times(self) -> list[float]:
        """Measured flight times [s]: from one racket's hit of a ball to the other's."""
        last: dict[int, HitEvent] = {}
        out = []
        for h in self.hits:
            prev = last.get(h.ball)
            if prev is not None and prev.arm != h.arm:
                out.append(h.t - prev.t)
            last[h.ball] = h
        return out

    def summary(self, *, balls: int, sim_time: float, wall_time: float) -> dict:
        def stats(ns: list[int]) -> dict:
            if not ns:
                return {"median": None, "p99": None}
            a = np.asarray(ns) / 1000.0
            return {
                "median": round(float(np.median(a)), 2),
                "p99": round(float(np.percentile(a, 99)), 2),
            }

        errors = [h.error for h in self.hits if h.error is not None]
        landings = [h.landing for h in self.hits if h.landing is not None]
        intervals = self.hit_intervals()
        flights = self.flight_times()
        F = float(np.median(flights)) if flights else None
        return {
            "balls": balls,
            "sim_time_s": round(sim_time, 6),
            "wall_time_s": round(wall_time, 3),
            "real_time_factor": round(sim_time / wall_time, 3) if wall_time > 0 else None,
            "hits": len(self.hits),
            "hits_per_arm": self.hits_per_arm(),
            "drops": len(self.drops),
            "first_drop_s": round(self.drops[0], 4) if self.drops else None,
            "max_consecutive_hits": self.max_consecutive,
            "tick_us": stats(self.tick_ns),
            "control_us": stats(self.control_ns),
            "qp_us": stats(self.qp_ns),
            "qp_failures": self.qp_failures,
            "impact_error_mm": {
                "median": round(float(np.median(errors)) * 1000, 3) if errors else None,
                "p95": round(float(np.percentile(errors, 95)) * 1000, 3) if errors else None,
            },
            "landing_error_mm": {
                "median": round(float(np.median(landings)) * 1000, 3) if landings else None,
                "p95": round(float(np.percentile(landings, 95)) * 1000, 3) if landings else None,
            },
            "hit_interval_s": {
                "median": round(float(np.median(intervals)), 4) if intervals else None,
                # Shannon's juggling theorem with zero dwell, F·H = V·N: with H = 2 rackets
                # each one hits every 2F/N (F: the measured flight time)
                "shannon": round(2.0 * F / max(balls, 1), 4) if F is not None else None,
            },
            "flight_time_s": {"median": round(F, 4) if F is not None else None},
        }
