"""The juggling pattern both the planner and the launcher work to: each racket's nominal
impact points b_j^i and directions n_j^i, the lanes they form, the flight time between the
rackets and how long a racket needs between two hits.

A *lane* is a pair of nominal points, one per racket, with the same index: a ball thrown from
lane k of one racket goes to lane k of the other. Balls take lanes in :func:`lane_order`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import flight
from .params import PlannerParams
from .trajectory import rest_to_rest_time

SIDES = ("left", "right")
"""racket 0 and racket 1"""


def other(arm: int) -> int:
    """The other racket of the two."""
    return 1 - arm


def lane_order(n: int) -> list[int]:
    """Lanes in the order balls take them: even lanes up, odd lanes down (0, 2, 4, 3, 1).

    A racket meets the balls in the same cyclic order as they were introduced, so this keeps
    every move between consecutive hits to at most two lane spacings."""
    return list(range(0, n, 2)) + [k for k in range(n - 1, 0, -1) if k % 2 == 1]


def nominal_flight_time(params: PlannerParams, p0: np.ndarray, p1: np.ndarray) -> float:
    """Flight time [s] of a throw from ``p0`` to ``p1`` as the planner's settings ask."""
    if params.throw == "apex":
        return flight.apex_flight_time(p0, p1, params.apex_height_m)
    return params.flight_time_s


def move_time(
    params: PlannerParams, p_from: np.ndarray, p_to: np.ndarray, *, limit: bool = False
) -> float:
    """Time [s] a racket needs between a hit at ``p_from`` and one at ``p_to``: its swing plus
    a smooth (quintic) move whose peak speed and acceleration are ``racket_speed_max`` and
    ``racket_acceleration_max`` (what the planner allows for when it times throws), or the
    ``_limit`` ones with ``limit`` (the least it can do)."""
    d = float(np.linalg.norm(p_to - p_from))
    if limit:
        v, a = params.racket_speed_limit, params.racket_acceleration_limit
    else:
        v, a = params.racket_speed_max, params.racket_acceleration_max
    return params.swing_time_s + rest_to_rest_time(d, v, a)


@dataclass(frozen=True)
class Pattern:
    """The nominal points of both rackets as arrays (built once per parameter change)."""

    points: tuple[np.ndarray, np.ndarray]
    """per racket, (k, 3) nominal impact points b_j^i [m]"""
    normals: tuple[np.ndarray, np.ndarray]
    """per racket, (k, 3) unit nominal directions n_j^i"""
    flight_time: float
    """F between the two middle nominal points [s] (Shannon's F)"""

    @classmethod
    def from_params(cls, params: PlannerParams) -> Pattern:
        sides = (params.left, params.right)
        points = tuple(np.array([pt.position for pt in s], dtype=float) for s in sides)
        normals = tuple(
            np.array([np.asarray(pt.normal) / np.linalg.norm(pt.normal) for pt in s]) for s in sides
        )
        a = points[0][len(points[0]) // 2]
        b = points[1][len(points[1]) // 2]
        return cls(points, normals, nominal_flight_time(params, a, b))  # type: ignore[arg-type]

    @property
    def lanes(self) -> int:
        """Number of lanes: the nominal points both rackets have."""
        return min(len(self.points[0]), len(self.points[1]))

    def lane_of_ball(self, ball: int) -> int:
        """The lane the launcher gives ball number ``ball``."""
        return lane_order(self.lanes)[ball % self.lanes]

    def nearest_lane(self, arm: int, p: np.ndarray) -> int:
        """Index of racket ``arm``'s nominal point nearest ``p`` horizontally."""
        pts = self.points[arm]
        return int(np.argmin(np.hypot(*(pts[:, :2] - p[:2]).T)))

    def rest_point(self, arm: int) -> tuple[np.ndarray, np.ndarray]:
        """Racket ``arm``'s middle nominal point and its unit direction."""
        k = len(self.points[arm]) // 2
        return self.points[arm][k], self.normals[arm][k]
