"""Impact planner: which racket hits which ball, where, when and how — and the racket's
reference motion, a timed sinusoid, that gets it there.

For every confirmed track the planner predicts where it descends through each racket's impact
height (eq. (1)); the racket with a nominal point b_j^i nearest to that intercept takes it. A
racket hits its balls in order of arrival, never two closer than it can move between. For the
next hit it plans the throw to the nominal point of the other racket in the same lane (the
cascade), with the flight time nudged so that the balls' arrivals at the other racket stay
apart; the racket normal comes from eq. (3) (``exact``) or the report's (4) (``eq4``), its
normal speed from eq. (3) with the model's α.

The reference between hits is a timed sinusoid: a (1 − cos) blend of position and normal from
where the racket was to the swing's start, then a half sine along the normal through the
impact point with the planned normal speed at the planned time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numba
import numpy as np

from . import fastplan, flight, impact
from .kinematics import ArmState, Reference, joint_acceleration_ratio
from .observer import BallEstimate
from .params import PlannerParams
from .pattern import Pattern, lane_order, move_time, nominal_flight_time, other
from .rotations import rotate_towards
from .trajectory import Quintic, State, segment_block, state_at

_NO_JACOBIAN = np.zeros((6, 0))
_NO_LIMITS = np.zeros(0)
"""what :meth:`Planner._reachable` gives its kernel when the arms' states are not known"""


@dataclass
class HitPlan:
    """One planned impact of one racket with one ball."""

    arm: int
    track: int
    t_hit: float
    """planned impact time [s]"""
    ball_hit: np.ndarray
    """ball centre at the impact [m]"""
    v_in: np.ndarray
    """ball velocity just before [m/s] (predicted)"""
    v_out: np.ndarray
    """wanted ball velocity just after [m/s]"""
    normal: np.ndarray
    """racket normal at the impact"""
    v_normal: float
    """racket speed along the normal at the impact [m/s], eq. (3)"""
    racket_hit: np.ndarray
    """blade centre at the impact [m]"""
    target: np.ndarray
    """where the ball is sent: a nominal point of the other racket [m]"""
    lane: int
    """index of the nominal point nearest the intercept"""
    flight_time: float
    """flight time of the throw [s]"""
    tilt_limited: bool = False


@dataclass
class Arrival:
    """A track's predicted descent through one racket's impact height."""

    track: int
    arm: int
    t: float
    p: np.ndarray
    v: np.ndarray
    lane: int
    distance: float
    """horizontal distance from the nearest nominal point [m]"""


@dataclass
class FlightSegments:
    """Free-flight pieces of the balls' paths, as arrays: ball ``track[i]`` is at ``p[i]``
    with velocity ``v[i]`` at ``t[i]`` and flies freely until ``until[i]``."""

    track: np.ndarray
    p: np.ndarray
    v: np.ndarray
    t: np.ndarray
    until: np.ndarray

    @classmethod
    def of(cls, rows: list[tuple[int, np.ndarray, np.ndarray, float, float]]) -> FlightSegments:
        """From (track, p, v, t, until) rows."""
        return cls(
            np.array([r[0] for r in rows], dtype=np.int64),
            np.array([r[1] for r in rows], dtype=float).reshape(-1, 3),
            np.array([r[2] for r in rows], dtype=float).reshape(-1, 3),
            np.array([r[3] for r in rows], dtype=float),
            np.array([r[4] for r in rows], dtype=float),
        )


@dataclass
class ArrivalTable:
    """The frame's arrivals (:meth:`Planner.predict_arrivals`) as arrays, for the kernels:
    ``items[i]`` is track ``track[i]`` at racket ``arm[i]`` at ``t[i]``, ``p[i]``, in lane
    ``lane[i]``."""

    items: list[Arrival]
    track: np.ndarray
    arm: np.ndarray
    t: np.ndarray
    p: np.ndarray
    lane: np.ndarray

    @classmethod
    def of(cls, arrivals: list[Arrival]) -> ArrivalTable:
        return cls(
            arrivals,
            np.array([a.track for a in arrivals], dtype=np.int64),
            np.array([a.arm for a in arrivals], dtype=np.int64),
            np.array([a.t for a in arrivals], dtype=float),
            np.array([a.p for a in arrivals], dtype=float).reshape(-1, 3),
            np.array([a.lane for a in arrivals], dtype=np.int64),
        )


@dataclass
class Path:
    """A racket's reference from now on: quintic segments of the blade centre and of its
    normal (a vector, normalised when read), in time order; the two share their times."""

    times: list[list[float]]
    """(t0, t1) of each segment"""
    position_blocks: list[np.ndarray]
    """the blade centre's segments, as their (12, 3) blocks (see `Quintic.block`)"""
    normal_blocks: list[np.ndarray]
    """the normal's segments, likewise"""

    @classmethod
    def of(cls, position: list[Quintic], normal: list[Quintic]) -> Path:
        """From the segments as quintics (the normal's over the position's times)."""
        return cls(
            [[q.t0, q.t1] for q in position], [q.block for q in position], [q.block for q in normal]
        )

    @classmethod
    def holding(cls, t: float, p: np.ndarray, n: np.ndarray) -> Path:
        return cls.of(
            [Quintic.between(t, t, State.at_rest(p), State.at_rest(p))],
            [Quintic.between(t, t, State.at_rest(n), State.at_rest(n))],
        )

    @property
    def position(self) -> list[Quintic]:
        """The blade centre's segments."""
        return [
            Quintic(t0, t1, b) for (t0, t1), b in zip(self.times, self.position_blocks, strict=True)
        ]

    @property
    def normal(self) -> list[Quintic]:
        """The normal's segments."""
        return [
            Quintic(t0, t1, b) for (t0, t1), b in zip(self.times, self.normal_blocks, strict=True)
        ]

    def _in_force(self, t: float) -> int:
        """Index of the segment that gives the reference at ``t``: the first that ends after
        ``t``, else the last."""
        for i, (_, t1) in enumerate(self.times):
            if t < t1:
                return i
        return len(self.times) - 1

    def segments_at(self, t: float) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(t0, t1, the position's block, the normal's block) of the segment in force at ``t``."""
        k = self._in_force(t)
        t0, t1 = self.times[k]
        return t0, t1, self.position_blocks[k], self.normal_blocks[k]

    def state(self, t: float) -> tuple[State, State]:
        """(position state, normal-vector state) at ``t``."""
        t0, t1, p, n = self.segments_at(t)
        return State(*state_at(t, t0, t1, p)), State(*state_at(t, t0, t1, n))

    def reference(self, t: float) -> Reference:
        t0, t1, p, n = self.segments_at(t)
        r = np.empty(12)  # one array, four views: a kernel's returned array costs ~0.4 µs
        _reference(t, t0, t1, p, t0, t1, n, r)
        return Reference(r[0:3], r[3:6], r[6:9], r[9:12])

    def then(self, t1: float, p: State, n: State) -> None:
        """Append a segment from the current end to (``p``, ``n``) at ``t1``."""
        t_last, t0 = self.times[-1]
        last_p = Quintic(t_last, t0, self.position_blocks[-1])
        last_n = Quintic(t_last, t0, self.normal_blocks[-1])
        q = Quintic.between(t0, t1, last_p.end, p)
        self.times.append([q.t0, q.t1])
        self.position_blocks.append(q.block)
        self.normal_blocks.append(Quintic.between(t0, t1, last_n.end, n).block)


@numba.njit(cache=True)
def _reference(t, p_t0, p_t1, p_block, n_t0, n_t1, n_block, out):
    """A path's reference at ``t`` from its segments in force (position and normal vector),
    written to ``out`` (12): the blade centre and its velocity, the normal n = x/‖x‖ and the
    angular velocity ω = n × ṅ with ṅ = (ẋ − n (n·ẋ))/‖x‖ (compiled: it runs every tick;
    np.dot as numpy's own, so the numbers are the same)."""
    p, v, _ = state_at(t, p_t0, p_t1, p_block)
    x, xd, _ = state_at(t, n_t0, n_t1, n_block)
    m = math.sqrt(np.dot(x, x))
    n = x / m
    nd = (xd - n * np.dot(n, xd)) / m
    w = np.cross(n, nd)
    out[0:3] = p
    out[3:6] = v
    out[6:9] = n
    out[9:12] = w


@numba.njit(cache=True)
def _hit_segments(
    t, p, v, a, x, xd, xdd, t_hit, racket_hit, v_normal, n, follow, p_rest, n_rest, rest_time
):
    """A hit's path from the current reference (blade centre p, v, a; normal vector x, ẋ, ẍ)
    at ``t``: the current state held, the approach to the impact point at ``t_hit`` moving
    at ``v_normal`` along ``n``, the follow-through at that velocity for ``follow`` s, and the
    return to rest in ``rest_time`` s. Returns the segments' (t0, t1) (4, 2) and the blocks of
    the blade centre's and of the normal's quintics (4, 12, 3), exactly as four
    :meth:`Path.then` steps from a held state make them (compiled: it runs at every re-plan,
    at every camera frame)."""
    zero = np.zeros(3)
    v_hit = v_normal * n
    after = racket_hit + v_hit * follow
    ends = (t, t_hit, t_hit + follow, t_hit + follow + rest_time)
    times = np.empty((4, 2))
    position = np.empty((4, 12, 3))
    normal = np.empty((4, 12, 3))
    t0 = t
    for k in range(4):
        T = max(ends[k] - t0, 1e-6)
        times[k, 0], times[k, 1] = t0, t0 + T
        if k == 0:
            position[k] = segment_block(T, p, v, a, p, v, a)
            normal[k] = segment_block(T, x, xd, xdd, x, xd, xdd)
        elif k == 1:
            position[k] = segment_block(T, p, v, a, racket_hit, v_hit, zero)
            normal[k] = segment_block(T, x, xd, xdd, n, zero, zero)
        elif k == 2:
            position[k] = segment_block(T, racket_hit, v_hit, zero, after, v_hit, zero)
            normal[k] = segment_block(T, n, zero, zero, n, zero, zero)
        else:
            position[k] = segment_block(T, after, v_hit, zero, p_rest, zero, zero)
            normal[k] = segment_block(T, n, zero, zero, n_rest, zero, zero)
        t0 = t0 + T
    return times, position, normal


@numba.njit(cache=True)
def _hit_path(
    t, t0, t1, p_block, n_block, t_hit, racket_hit, v_normal, n, follow, rest_p, rest_n,
    contact_offset, rest_time,
):  # fmt: skip
    """:func:`_hit_segments` from the reference at ``t`` given by the segments in force (over
    [t0, t1], the blade centre's ``p_block`` and the normal's ``n_block``), back to the rest
    pose (``rest_p`` − ``contact_offset`` ``rest_n``, ``rest_n``): what
    :meth:`ArmPlanner._to_hit` builds, in one call."""
    p, v, a = state_at(t, t0, t1, p_block)
    x, xd, xdd = state_at(t, t0, t1, n_block)
    p_rest = rest_p - contact_offset * rest_n
    return _hit_segments(
        t, p, v, a, x, xd, xdd, t_hit, racket_hit, v_normal, n, follow, p_rest, rest_n, rest_time
    )


@dataclass
class ArmPlanner:
    """The reference of one racket: plans are given to it, it turns them into motion.

    For a plan it asks for one smooth approach from wherever the reference is to the impact
    (the planned point, moving along the planned normal at the planned speed, eq. (3)), a
    follow-through at that speed along the normal, and a return to its rest pose; the next
    plan usually replaces the return, from the follow-through's moving state. A new or
    changed plan restarts the approach from the reference's current position, velocity and
    acceleration, so the reference never jumps; within ``freeze_time`` of the impact the plan
    is no longer changed."""

    index: int
    contact_offset: float
    """ball radius + half the blade thickness [m]"""
    swing_time: float
    """the follow-through (at the impact's velocity) lasts swing_time/2 after the impact [s]"""
    commit_time: float
    """the plan is kept for its ball from this long before the impact [s]"""
    rest_time: float
    """time back to the rest pose when there is no ball to play [s]"""
    freeze_time: float
    """no change to a plan this close to its impact [s]"""
    rest: tuple[np.ndarray, np.ndarray]
    """the middle nominal point and its direction: where the racket waits"""
    plan: HitPlan | None = None
    path: Path | None = None
    last_hit_t: float = -math.inf
    last_plan: HitPlan | None = None
    history: deque[HitPlan] = field(default_factory=lambda: deque(maxlen=64))
    """the latest plans that reached their impact time (for tests)"""
    completed: list[HitPlan] = field(default_factory=list)
    """plans completed since the last :meth:`Planner.take_completed`"""

    def rest_pose(self) -> tuple[np.ndarray, np.ndarray]:
        p, n = self.rest
        return p - self.contact_offset * n, n

    def start(self, t: float, p: np.ndarray, n: np.ndarray) -> None:
        """Hold the racket at (``p``, ``n``) from ``t`` (no plan)."""
        self.path = Path.holding(t, p, n)
        self.plan = None

    def _in_force(self, t: float) -> tuple[float, float, np.ndarray, np.ndarray]:
        """:meth:`Path.segments_at` ``t`` of the path (without one, of the rest pose held from
        ``t``: the state :meth:`_current` gives)."""
        path = self.path
        if path is None:
            path = Path.holding(t, *self.rest_pose())
        return path.segments_at(t)

    def _current(self, t: float) -> tuple[State, State]:
        if self.path is None:
            p, n = self.rest_pose()
            return State.at_rest(p), State.at_rest(n)
        return self.path.state(t)

    def _to_rest(self, t: float) -> None:
        """From the current reference to the rest pose."""
        ps, ns = self._current(t)
        self.path = Path.of([Quintic.between(t, t, ps, ps)], [Quintic.between(t, t, ns, ns)])
        p, n = self.rest_pose()
        self.path.then(t + self.rest_time, State.at_rest(p), State.at_rest(n))

    def _to_hit(self, t: float, plan: HitPlan) -> None:
        """From the current reference: approach, impact, follow-through, back to rest."""
        t0, t1, p_block, n_block = self._in_force(t)
        rest_p, rest_n = self.rest
        times, position, normal = _hit_path(
            t, t0, t1, p_block, n_block, plan.t_hit, plan.racket_hit, plan.v_normal,
            plan.normal, self.swing_time / 2, rest_p, rest_n, self.contact_offset,
            self.rest_time,
        )  # fmt: skip
        self.path = Path(times.tolist(), list(position), list(normal))

    def approach(self, t: float, plan: HitPlan) -> Quintic:
        """The approach the racket would take from its reference at ``t`` to ``plan``."""
        ps, _ = self._current(t)
        return Quintic.between(
            t, plan.t_hit, ps, State(plan.racket_hit, plan.v_normal * plan.normal, np.zeros(3))
        )

    def set_plan(self, t: float, plan: HitPlan | None) -> None:
        """Adopt ``plan`` (None: no ball to play, go to rest); the path restarts from here."""
        current = self.plan
        if plan is None:
            if current is not None:
                self.plan = None
                self._to_rest(t)
            return
        if current is not None and current.track == plan.track and self.frozen(t):
            return  # too close to the impact to change anything
        self.plan = plan
        self._to_hit(t, plan)

    def frozen(self, t: float) -> bool:
        """Whether the plan can no longer change (from ``freeze_time`` before its impact)."""
        return self.plan is not None and t >= self.plan.t_hit - self.freeze_time

    def committed(self, t: float) -> bool:
        """Whether the racket is bound to its plan's ball (from ``commit_time`` before its
        impact until the follow-through ends)."""
        return self.plan is not None and t >= self.plan.t_hit - self.commit_time

    def finish_if_done(self, t: float) -> None:
        """End the plan once the follow-through is over (the path goes on to rest)."""
        plan = self.plan
        if plan is not None and t >= plan.t_hit + self.swing_time / 2:
            self.last_hit_t = plan.t_hit
            self.last_plan = plan
            self.history.append(plan)
            self.completed.append(plan)
            self.plan = None

    def reference(self, t: float) -> Reference:
        if self.path is None:
            p, n = self.rest_pose()
            return Reference(p, np.zeros(3), n, np.zeros(3))
        return self.path.reference(t)


def _hit_plan(
    arr: Arrival,
    target: np.ndarray,
    F: float,
    v_out: np.ndarray,
    n: np.ndarray,
    limited: bool,
    vn: float,
    racket_hit: np.ndarray,
) -> HitPlan:
    """The plan of the hit of arrival ``arr`` from its numbers."""
    return HitPlan(
        arm=arr.arm,
        track=arr.track,
        t_hit=arr.t,
        ball_hit=arr.p,
        v_in=arr.v,
        v_out=v_out,
        normal=n,
        v_normal=vn,
        racket_hit=racket_hit,
        target=target,
        lane=arr.lane,
        flight_time=F,
        tilt_limited=limited,
    )


class Planner:
    """Assigns balls to rackets and plans every racket's next hit (see the module docstring)."""

    def __init__(self, params: PlannerParams, *, contact_offset: float, ball_count: int) -> None:
        self.contact_offset = contact_offset
        pattern = Pattern.from_params(params)
        self.arms = [
            ArmPlanner(
                i,
                contact_offset,
                params.swing_time_s,
                params.commit_time_s,
                params.rest_time_s,
                params.freeze_time_s,
                pattern.rest_point(i),
            )
            for i in (0, 1)
        ]
        self.arrivals: list[Arrival] = []
        self.lanes: dict[int, int] = {}
        """lane (index of the nominal point pair) of each track"""
        self.owners: dict[int, int] = {}
        """the racket each track was last given to"""
        self._states: list[ArmState] | None = None
        self._segments = FlightSegments.of([])
        """the balls' predicted free flights (see :meth:`_flight_segments`)"""
        self.alpha = params.alpha
        """α of eq. (3) in the last plans (given with each update: the observer owns it)"""
        self.configure(params, ball_count)

    def configure(self, params: PlannerParams, ball_count: int) -> None:
        self.params = params
        self.ball_count = max(ball_count, 1)
        self.pattern = pattern = Pattern.from_params(params)
        for a in self.arms:
            a.swing_time = params.swing_time_s
            a.commit_time = params.commit_time_s
            a.rest_time = params.rest_time_s
            a.freeze_time = params.freeze_time_s
            a.rest = pattern.rest_point(a.index)
        # the distinct heights of each racket's nominal points: one descent computation each
        self._heights = [np.unique(pts[:, 2]) for pts in pattern.points]
        # the candidate flight times' offsets from nominal, and the tilt limit, as
        # _choose_flight_time and rotate_towards compute them
        adjust = params.flight_time_adjust_s
        grid = round(2 * adjust / params.flight_time_grid_s) + 1 if adjust > 0.0 else 0
        self._offsets = np.linspace(-adjust, adjust, grid)
        max_tilt = math.radians(params.max_tilt_deg)
        self._tilt = (max_tilt, float(np.cos(max_tilt)), float(np.sin(max_tilt)))

    def reset(self) -> None:
        for a in self.arms:
            a.plan = None
            a.path = None
            a.last_hit_t = -math.inf
            a.last_plan = None
            a.history.clear()
            a.completed.clear()
        self.arrivals = []
        self.lanes = {}
        self.owners = {}

    def plan_at(self, arm: int, t: float, window: float) -> HitPlan | None:
        """Racket ``arm``'s plan (current or last) whose impact time is within ``window`` [s]
        of ``t`` (to compare a hit with what was planned)."""
        a = self.arms[arm]
        for cand in (a.plan, a.last_plan):
            if cand is not None and abs(cand.t_hit - t) < window:
                return cand
        return None

    def take_completed(self) -> list[HitPlan]:
        """The plans that reached their impact time since the last call (oldest first)."""
        out = []
        for a in self.arms:
            out += a.completed
            a.completed = []
        return out

    # -- prediction ----------------------------------------------------------------------------

    def _arrival(self, est: BallEstimate, arm: int) -> Arrival | None:
        """Where and when ``est`` descends through racket ``arm``'s impact height(s), at the
        nominal point nearest to where it comes down (per ball and racket what
        `fastplan.arrivals` computes for all balls in :meth:`predict_arrivals`)."""
        dt, p, v, lane, dist = fastplan.arrival(
            est.p, est.v, self._heights[arm], self.pattern.points[arm]
        )
        if lane < 0:
            return None
        return Arrival(est.track, arm, est.t + dt, p, v, lane, dist)

    def predict_arrivals(self, estimates: list[BallEstimate]) -> list[Arrival]:
        """Each confirmed track's next arrival at the racket whose nominal points are nearest,
        with its lane.

        A new track takes the free lane nearest to where it arrives and keeps it (so a ball
        that drifts between lanes is steered back by its next throw instead of joining
        another ball's lane). The tracks of ``estimates`` are distinct."""
        pp = self.params
        heights, points = self._heights, self.pattern.points
        choice, numbers = fastplan.arrivals(
            np.array([e.p for e in estimates], dtype=float).reshape(-1, 3),
            np.array([e.v for e in estimates], dtype=float).reshape(-1, 3),
            np.array([self.owners.get(e.track, -1) for e in estimates], dtype=np.int64),
            heights[0], points[0], heights[1], points[1], pp.reach_m, pp.arm_hysteresis_m,
        )  # fmt: skip
        out = []
        choices, rows = choice.tolist(), numbers.tolist()
        for i, est in enumerate(estimates):
            arm, lane = choices[i]
            if arm < 0:
                continue
            self.owners[est.track] = arm
            dt, dist = rows[i][0], rows[i][7]
            p, v = numbers[i, 1:4], numbers[i, 4:7]
            out.append(Arrival(est.track, arm, est.t + dt, p, v, lane, dist))
        out.sort(key=lambda a: a.t)
        alive = {e.track for e in estimates}
        self.lanes = {k: v for k, v in self.lanes.items() if k in alive}
        self.owners = {k: v for k, v in self.owners.items() if k in alive}
        n_lanes = self.pattern.lanes
        taken = {v for v in self.lanes.values() if v < n_lanes}
        for a in out:
            lane = self.lanes.get(a.track)
            if lane is None or lane >= n_lanes:
                rank = {k: i for i, k in enumerate(lane_order(n_lanes))}
                pts = self.pattern.points[a.arm][:n_lanes]
                dist = np.hypot(*(pts[:, :2] - a.p[:2]).T)
                # nearest first; lanes about as near (1 cm) in the order balls take them, so
                # that a ball arriving between two lanes does not flip between them
                order = sorted(range(n_lanes), key=lambda k: (round(float(dist[k]), 2), rank[k]))
                free = [k for k in order if k not in taken]
                lane = free[0] if free else order[0]
                taken.add(lane)
                self.lanes[a.track] = lane  # kept from now on
            a.lane = lane
        return out

    # -- planning ------------------------------------------------------------------------------

    def _plan_hit(self, arr: Arrival, table: ArrivalTable, previous: HitPlan | None) -> HitPlan:
        """The plan for ``arr`` among the frame's arrivals ``table``: :meth:`_plan_hit_readable`'s,
        bit for bit, by the kernels of `engine.fastplan` (the readable code takes the rare
        case they leave to it)."""
        pp = self.params
        there = other(arr.arm)
        points_there = self.pattern.points[there]
        target = points_there[arr.lane]
        F = nominal_flight_time(pp, arr.p, target)
        s = self._segments
        same = previous is not None and previous.track == arr.track
        max_tilt, cos_tilt, sin_tilt = self._tilt
        if pp.flight_time_adjust_s > 0.0:
            F = fastplan.flight_time(
                F, arr.t, arr.p, target, arr.track, there, points_there,
                table.track, table.arm, table.t, table.p, table.lane,
                s.track, s.p, s.v, s.t, s.until,
                previous.flight_time if same else math.nan,
                pp.flight_time_adjust_s, self._offsets, pp.min_flight_time_s,
                pp.ball_clearance_m, pp.timing_margin_s, pp.swing_time_s,
                pp.racket_speed_max, pp.racket_acceleration_max,
            )  # fmt: skip
        status, v_out, n, limited, vn, racket_hit = fastplan.hit_numbers(
            F, arr.p, arr.v, target, self.pattern.normals[arr.arm][arr.lane],
            pp.normal_law == "exact", max_tilt, cos_tilt, sin_tilt, self.alpha,
            self.contact_offset, 2.0,
        )  # fmt: skip
        if status != 0:
            return self._plan_hit_readable(arr, table.items, previous)
        return _hit_plan(arr, target, F, v_out, n, limited, vn, racket_hit)

    def _plan_hit_readable(
        self, arr: Arrival, arrivals: list[Arrival], previous: HitPlan | None
    ) -> HitPlan:
        """The plan for ``arr`` (the readable definition of :meth:`_plan_hit`): the throw to
        the other racket's point of its lane, its flight time chosen by
        :meth:`_choose_flight_time`, the normal by the law and the tilt limit, the racket's
        normal speed by eq. (3)."""
        pp = self.params
        target = self.pattern.points[other(arr.arm)][arr.lane]
        F = nominal_flight_time(pp, arr.p, target)
        F = self._choose_flight_time(arr, arrivals, target, F, previous)
        v_out = flight.throw_velocity(arr.p, target, F)
        law = impact.normal_exact if pp.normal_law == "exact" else impact.normal_eq4
        n = law(arr.v, v_out)
        n, limited = rotate_towards(
            n, self.pattern.normals[arr.arm][arr.lane], math.radians(pp.max_tilt_deg)
        )
        vn = impact.racket_normal_speed(arr.v, v_out, n, self.alpha)
        racket_hit = arr.p - self.contact_offset * n
        return _hit_plan(arr, target, F, v_out, n, limited, vn, racket_hit)

    def _choose_flight_time(
        self,
        arr: Arrival,
        arrivals: list[Arrival],
        target: np.ndarray,
        F: float,
        previous: HitPlan | None,
    ) -> float:
        """Nudge the flight time so the ball reaches the other racket with enough time to
        spare before and after the other balls expected there ("change the apex" rather than
        have two balls due at once).

        Expected at the other racket: the balls flying there now, and the balls about to reach
        this racket (thrown on after about one flight time, to the point of their lane). Each
        needs a gap of at least the racket's move time between the two impact points; among
        the flight times within ``flight_time_adjust_s`` of the nominal one that leave every
        gap and keep the ball ``ball_clearance_m`` from every other ball's path (free flight
        until its next impact, or the throw planned for it), the nearest to nominal wins; if
        none does, the clear one with the most room, else the one that passes farthest.
        """
        pp = self.params
        adjust = pp.flight_time_adjust_s
        there = other(arr.arm)
        expected_t, expected_need = [], []
        for a in arrivals:
            if a.track == arr.track:
                continue
            if a.arm == there:
                t_e, p_e = a.t, a.p
            else:
                t_e, p_e = a.t + F, self.pattern.points[there][a.lane]
            expected_t.append(t_e)
            expected_need.append(move_time(pp, p_e, target) + pp.timing_margin_s)
        segments = self._segments
        if adjust <= 0.0 or not (expected_t or np.any(segments.track != arr.track)):
            return F
        t_e = np.array(expected_t, dtype=float)
        need = np.array(expected_need, dtype=float)

        def assess(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """(timing room [s], clearance [m]) of each flight time in ``f``."""
            s = segments
            return fastplan.room_and_clearance(
                f, arr.t, arr.p, target, t_e, need, arr.track, s.track, s.p, s.v, s.t, s.until
            )

        gap = pp.ball_clearance_m
        if previous is not None and previous.track == arr.track:
            f_prev = previous.flight_time
            if abs(f_prev - F) <= adjust + 1e-9:
                room, clear = assess(np.array([f_prev]))
                if room[0] >= 0.0 and clear[0] >= gap:
                    return f_prev  # hysteresis: keep a choice that still works
        grid = round(2 * adjust / pp.flight_time_grid_s) + 1
        candidates = F + np.linspace(-adjust, adjust, grid)
        candidates = candidates[candidates > pp.min_flight_time_s]
        if len(candidates) == 0:
            return F
        rooms, clears = assess(candidates)
        clear = clears >= gap
        ok = (rooms >= 0.0) & clear
        if ok.any():
            c = candidates[ok]
            return float(c[np.argmin(np.abs(c - F))])
        if clear.any():
            return float(candidates[clear][np.argmax(rooms[clear])])
        return float(candidates[np.argmax(clears)])

    def update(
        self,
        t: float,
        estimates: list[BallEstimate],
        alpha: float,
        states: list[ArmState] | None = None,
    ) -> None:
        """Re-plan every racket's next hit from the current estimates, with the model's α of
        eq. (3) (the observer's: it owns the model α, and learns it if asked to) and the
        arms' current ``states`` (joint encoders: what their joints can do at this pose)."""
        pp = self.params
        self.alpha = alpha
        self._states = states
        for a in self.arms:
            a.finish_if_done(t)
        arrivals = self.predict_arrivals(estimates)
        self.arrivals = arrivals
        self._segments = self._flight_segments(t, estimates, arrivals)
        table = ArrivalTable.of(arrivals)
        for a in self.arms:
            mine = [x for x in arrivals if x.arm == a.index]
            current = a.plan
            if a.committed(t):
                self.lanes[current.track] = current.lane
                arr = next((x for x in mine if x.track == current.track), None)
                replan = arr is not None and abs(arr.t - current.t_hit) < pp.replan_tolerance_s
                if replan and not a.frozen(t):  # (set_plan would keep a frozen plan)
                    a.set_plan(t, self._plan_hit(arr, table, current))
                continue
            chosen = None
            for x in mine:
                if x.t < t + pp.min_lead_s:
                    continue
                same = current is not None and current.track == x.track
                plan = self._plan_hit(x, table, current if same else None)
                if self._reachable(a, t, plan, keep=same):
                    chosen = plan
                    break
            a.set_plan(t, chosen)

    def _flight_segments(
        self, t: float, estimates: list[BallEstimate], arrivals: list[Arrival]
    ) -> FlightSegments:
        """Where the balls will be: free-flight pieces — each track from its estimate until its
        next arrival at a racket, and the throws already planned (from their impact for their
        flight time)."""
        due = {a.track: a.t for a in arrivals}
        rows = [(e.track, e.p, e.v, e.t, due.get(e.track, e.t + 1.0)) for e in estimates]
        for a in self.arms:
            plan = a.plan
            if plan is not None:
                rows.append(
                    (
                        plan.track,
                        plan.ball_hit,
                        plan.v_out,
                        plan.t_hit,
                        plan.t_hit + plan.flight_time,
                    )
                )
        return FlightSegments.of(rows)

    def _reachable(self, arm: ArmPlanner, t: float, plan: HitPlan, *, keep: bool) -> bool:
        """Whether the racket can get from its reference now to ``plan`` within the racket
        speed and acceleration a move may need (``racket_*_limit``) and within its joints'
        acceleration limits at its current pose. The ball it is already after keeps it while
        it needs no more than ``keep_margin`` times that (compiled: :meth:`_reachable_readable`
        is its definition)."""
        pp = self.params
        t0, t1, block, _ = arm._in_force(t)
        f = pp.keep_margin if keep else 1.0
        states = self._states
        if states is not None:
            J, ddq_max = states[arm.index].J, states[arm.index].ddq_max
        else:
            J, ddq_max = _NO_JACOBIAN, _NO_LIMITS
        return fastplan.approach_fits(
            t, t0, t1, block, plan.t_hit, plan.racket_hit, plan.v_normal, plan.normal,
            f * pp.racket_speed_limit, f * pp.racket_acceleration_limit, f, J, ddq_max,
        )  # fmt: skip

    def _reachable_readable(self, arm: ArmPlanner, t: float, plan: HitPlan, *, keep: bool) -> bool:
        """:meth:`_reachable`, readable (its definition)."""
        pp = self.params
        speed, accel = arm.approach(t, plan).peaks()
        f = pp.keep_margin if keep else 1.0
        if speed > f * pp.racket_speed_limit:
            return False
        if float(np.linalg.norm(accel)) > f * pp.racket_acceleration_limit:
            return False
        states = self._states
        if states is not None:
            return joint_acceleration_ratio(states[arm.index], accel) <= f
        return True

    def references(self, t: float) -> list[Reference]:
        for a in self.arms:
            a.finish_if_done(t)
        return [a.reference(t) for a in self.arms]
