"""Introducing balls: a launcher above the rackets drops each ball onto a nominal impact point
at a time that suits the pattern, one ball at a time, and again after a drop.

The launcher is part of the world (a person feeding balls): it sees the true balls, not the
observer's estimates. For N balls with flight time F between the rackets, a pattern with
evenly spaced hits at each racket (every 2F/N, Shannon's theorem with zero dwell) has ball k
reach the left racket at 2F·k/N (mod 2F); a ball whose slot falls in the second half reaches the
right racket first, F earlier. Each ball has its own lane (a pair of nominal points, one per
racket; :func:`engine.pattern.lane_order`), so balls crossing in opposite directions do not
share a vertical plane while there are at least as many lanes as balls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .flight import G, descent_time
from .params import Params
from .pattern import Pattern, move_time, other
from .world import MAX_BALLS, World


@dataclass
class Launch:
    ball: int
    t_drop: float
    """when the ball is released [s]"""
    t_arrival: float
    """when it reaches the impact height [s]"""
    side: int
    position: np.ndarray
    """release point [m]"""


class Launcher:
    def __init__(self, params: Params, rng: np.random.Generator | None = None) -> None:
        self.pending: dict[int, Launch] = {}
        self.launches = 0
        self.rng = rng
        """the simulation's seeded random numbers (the release spread draws from them)"""
        self.configure(params)

    def configure(self, params: Params) -> None:
        self.params = params
        self.count = params.balls.count
        self.pattern = Pattern.from_params(params.planner)
        self.F = self.pattern.flight_time
        self.h = params.balls.launch_height_m
        self.fall_time = math.sqrt(2.0 * self.h / G)
        self.points = self.pattern.points

    def reset(self) -> None:
        """Schedule every ball of the pattern (called with the world at t = 0)."""
        self.pending = {}
        n = self.count
        t_first = max(self.params.balls.first_arrival_s, self.fall_time)
        for k in range(n):
            tau = 2.0 * self.F * k / n
            side = 0 if tau < self.F - 1e-9 else 1
            self._schedule(k, side, t_first + (tau if side == 0 else tau - self.F))

    def lane(self, ball: int) -> int:
        return self.pattern.lane_of_ball(ball)

    def _release_point(self, ball: int, side: int) -> np.ndarray:
        """Above the racket's middle nominal point, where it waits: the first hit needs no
        move, and sends the ball on to its own lane. With ``balls.launch_spread_m`` > 0 the
        point moves horizontally to a uniform random point of the disc of that radius."""
        middle = self.pattern.rest_point(side)[0]
        point = middle + np.array([0.0, 0.0, self.h])
        spread = self.params.balls.launch_spread_m
        if spread > 0.0:
            if self.rng is None:
                raise RuntimeError("balls.launch_spread_m > 0 needs the simulation's rng")
            radius = spread * math.sqrt(self.rng.random())
            angle = 2.0 * math.pi * self.rng.random()
            point[:2] += radius * np.array([math.cos(angle), math.sin(angle)])
        return point

    def _schedule(self, ball: int, side: int, t_arrival: float) -> None:
        self.pending[ball] = Launch(
            ball, t_arrival - self.fall_time, t_arrival, side, self._release_point(ball, side)
        )

    def set_count(self, world: World, t: float) -> None:
        """Bring the number of balls in play to ``count``: park extras, schedule new ones."""
        for i in range(MAX_BALLS):
            if i >= self.count:
                self.pending.pop(i, None)
                if world.active[i]:
                    world.park_ball(i)
            elif not world.active[i] and i not in self.pending:
                self.schedule_free_slot(world, i, t)

    def _expected_arrivals(
        self, world: World, t: float, exclude: int | None = None
    ) -> list[list[tuple[float, int]]]:
        """(time, lane) of the coming arrivals at each racket's impact height, of the balls in
        play and of those about to be released, over the next few cycles."""
        out: list[list[tuple[float, int]]] = [[], []]
        z = [float(self.points[s][:, 2].mean()) for s in (0, 1)]
        for i in np.flatnonzero(world.active):
            p, v = world.ball_position(i), world.ball_velocity(i)
            for side in (0, 1):
                dt = descent_time(p, v, z[side])
                if dt is None:
                    continue
                q = p + v * dt  # horizontal position where it descends
                if abs(q[1] - self.points[side][:, 1].mean()) < self.params.balls.side_band_m:
                    self._add_cycle(out, side, t + dt, self.pattern.nearest_lane(side, q))
                    break
        for launch in self.pending.values():
            if launch.ball != exclude:
                self._add_cycle(out, launch.side, launch.t_arrival, self.lane(launch.ball))
        return out

    def _add_cycle(self, out, side: int, t_arr: float, lane: int) -> None:
        for m in range(4):
            out[side].append((t_arr + 2 * m * self.F, lane))
            out[other(side)].append((t_arr + (2 * m + 1) * self.F, lane))

    def _room(self, expected: list[tuple[float, int]], side: int, ball: int, t_arr: float) -> float:
        """Time to spare [s] if ``ball`` reaches racket ``side`` at ``t_arr``: the smallest gap
        to another expected arrival there, minus what the racket needs between the two: the
        quickest move between the lanes it may make (the planner's ``racket_*_limit``) and
        its timing margin, and at least ``min_spacing`` of the pattern's even spacing 2F/N
        (the throws' timing re-spaces the pattern after that)."""
        if not expected:
            return math.inf
        pts = self.points[side]
        mine = self.pattern.rest_point(side)[0]
        even = self.params.balls.min_spacing * 2.0 * self.F / max(self.count, 1)
        room = math.inf
        for t_e, lane in expected:
            other_point = pts[min(lane, len(pts) - 1)]
            move = move_time(self.params.planner, other_point, mine, limit=True)
            need = max(move + self.params.planner.timing_margin_s, even)
            room = min(room, abs(t_e - t_arr) - need)
        return room

    def schedule_free_slot(self, world: World, ball: int, t: float, delay: float = 0.0) -> None:
        """Schedule ``ball`` into the emptiest slot of the running pattern: the earliest
        arrival with room to spare at its racket (see :meth:`_room`), else the roomiest."""
        expected = self._expected_arrivals(world, t, exclude=ball)
        bp = self.params.balls
        earliest = t + delay + self.fall_time + bp.release_margin_s
        candidates = earliest + np.arange(0.0, 2.0 * self.F, bp.slot_grid_s)
        best = None
        for side in (0, 1):
            for tc in candidates:
                room = self._room(expected[side], side, ball, float(tc))
                score = (room >= 0.0, -tc if room >= 0.0 else room)
                if best is None or score > best[0]:
                    best = (score, side, tc)
                if room >= 0.0:
                    break
        _, side, tc = best
        self._schedule(ball, side, float(tc))

    def tick(self, world: World, t: float) -> list[int]:
        """Release the balls whose time has come; returns their indices."""
        released = []
        for ball, launch in list(self.pending.items()):
            if t + 1e-9 >= launch.t_drop:
                # the pattern may have moved since the slot was chosen (throws are re-timed
                # as they happen): release only into a slot that is still free
                expected = self._expected_arrivals(world, t, exclude=ball)
                if self._room(expected[launch.side], launch.side, ball, launch.t_arrival) < 0.0:
                    self.schedule_free_slot(world, ball, t)  # a later slot, released then
                    continue
                world.place_ball(ball, launch.position, np.zeros(3))
                del self.pending[ball]
                released.append(ball)
                self.launches += 1
        return released
