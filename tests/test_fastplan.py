"""The planner's compiled kernels give the readable code's numbers, bit for bit: checked at
every call during short runs (the inputs a real run gives them) and on random inputs."""

import math

import numba
import numpy as np
import pytest

from engine import fastplan, flight, impact, presets
from engine.observer import BallEstimate
from engine.params import PlannerParams, with_value
from engine.pattern import move_time
from engine.planner import ArmPlanner, Arrival, HitPlan, Planner, _hit_segments
from engine.rotations import rotate_towards
from engine.simulation import Simulation


def _same(a, b) -> bool:
    """Equal to the bit: arrays by np.array_equal, everything else by ==."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def _same_plan(a: HitPlan, b: HitPlan) -> bool:
    return all(_same(getattr(a, k), getattr(b, k)) for k in HitPlan.__dataclass_fields__)


def _readable_to_hit(arm: ArmPlanner, t: float, plan: HitPlan):
    """The segments `ArmPlanner._to_hit` made before `_hit_path` (its state read in Python)."""
    ps, ns = arm._current(t)
    p_rest, n_rest = arm.rest_pose()
    return _hit_segments(
        t, ps.p, ps.v, ps.a, ns.p, ns.v, ns.a, plan.t_hit, plan.racket_hit, plan.v_normal,
        plan.normal, arm.swing_time / 2, p_rest, n_rest, arm.rest_time,
    )  # fmt: skip


class Mirror:
    """Wraps the planner's fast paths to compare each call with its readable version."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.counts = dict.fromkeys(("plan", "reach", "fits", "path", "limited", "nudged"), 0)
        plan_hit, reachable, to_hit = Planner._plan_hit, Planner._reachable, ArmPlanner._to_hit

        def checked_plan_hit(planner, arr, table, previous):
            plan = plan_hit(planner, arr, table, previous)
            assert _same_plan(plan, planner._plan_hit_readable(arr, table.items, previous))
            self.counts["plan"] += 1
            self.counts["limited"] += plan.tilt_limited
            self.counts["nudged"] += plan.flight_time != planner.params.flight_time_s
            return plan

        def checked_reachable(planner, arm, t, plan, *, keep):
            t0, t1, block, _ = arm._in_force(t)
            got = fastplan.approach_peaks(
                t, t0, t1, block, plan.t_hit, plan.racket_hit, plan.v_normal, plan.normal
            )
            speed, accel = arm.approach(t, plan).peaks()
            assert _same(got, (speed, accel, float(np.linalg.norm(accel))))
            fits = reachable(planner, arm, t, plan, keep=keep)
            assert fits is planner._reachable_readable(arm, t, plan, keep=keep)
            self.counts["reach"] += 1
            self.counts["fits"] += fits
            return fits

        def checked_to_hit(arm, t, plan):
            want = _readable_to_hit(arm, t, plan)
            to_hit(arm, t, plan)
            times = [[q.t0, q.t1] for q in arm.path.position]
            assert times == want[0].tolist()
            assert times == [[q.t0, q.t1] for q in arm.path.normal]
            for segments, blocks in ((arm.path.position, want[1]), (arm.path.normal, want[2])):
                for q, b in zip(segments, blocks, strict=True):
                    assert np.array_equal(q.block, b)
            self.counts["path"] += 1

        monkeypatch.setattr(Planner, "_plan_hit", checked_plan_hit)
        monkeypatch.setattr(ArmPlanner, "_to_hit", checked_to_hit)
        monkeypatch.setattr(Planner, "_reachable", checked_reachable)


@pytest.mark.parametrize(
    ("preset", "changes", "seed"),
    [
        ("three_ball_cascade", {}, 5),
        ("five_balls", {}, 3),
        ("two_balls", {"planner.normal_law": "eq4", "planner.max_tilt_deg": 4.0}, 2),
    ],
)
def test_every_fast_plan_path_and_approach_is_the_readable_one(preset, changes, seed, monkeypatch):
    params = presets.load(preset)
    for key, value in changes.items():
        params = with_value(params, key, value)
    mirror = Mirror(monkeypatch)
    Simulation(params, seed=seed).run(4.0)
    c = mirror.counts
    assert c["plan"] > 200 and c["path"] > 200, c
    assert c["reach"] > 100 and c["fits"] > 0, c
    if preset == "three_ball_cascade":
        assert c["fits"] < c["reach"], c  # some approaches do not fit
    if changes:
        assert c["limited"] > 20, c
    else:
        assert c["nudged"] > 5, c


def test_move_time_kernel_is_the_pattern_s():
    pp = PlannerParams()
    rng = np.random.default_rng(11)
    for _ in range(2000):
        a, b = rng.normal(size=3) * rng.uniform(0.0, 1.0), rng.normal(size=3)
        if rng.uniform() < 0.05:
            b = a.copy()
        got = fastplan.move_time(
            a, b, pp.swing_time_s, pp.racket_speed_max, pp.racket_acceleration_max
        )
        assert got == move_time(pp, a, b)


def _readable_hit_numbers(F, p, v_in, target, nominal, law, max_tilt, alpha, offset):
    """`Planner._plan_hit_readable` after its flight time."""
    v_out = flight.throw_velocity(p, target, F)
    n = (impact.normal_exact if law == "exact" else impact.normal_eq4)(v_in, v_out)
    n, limited = rotate_towards(n, nominal, max_tilt)
    vn = impact.racket_normal_speed(v_in, v_out, n, alpha)
    return v_out, n, limited, vn, p - offset * n


@pytest.mark.parametrize("law", ["exact", "eq4"])
def test_hit_numbers_kernel_is_the_readable_chain(law):
    rng = np.random.default_rng(12)
    limited = 0
    for _ in range(3000):
        F = rng.uniform(0.3, 1.5)
        p, target = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3
        v_in = rng.normal(size=3) + np.array([0.0, 0.0, -3.0])
        nominal = rng.normal(size=3) * 0.1 + np.array([0.0, 0.0, 1.0])
        nominal /= np.linalg.norm(nominal)
        max_tilt = math.radians(rng.choice([rng.uniform(0.5, 40.0), 180.0]))
        if rng.uniform() < 0.02:
            nominal = -nominal  # opposite: the degenerate axis
        alpha, offset = rng.uniform(0.5, 1.0), rng.uniform(0.0, 0.05)
        want = _readable_hit_numbers(F, p, v_in, target, nominal, law, max_tilt, alpha, offset)
        status, *got = fastplan.hit_numbers(
            F, p, v_in, target, nominal, law == "exact", max_tilt,
            float(np.cos(max_tilt)), float(np.sin(max_tilt)), alpha, offset, 2.0,
        )  # fmt: skip
        assert status == 0
        assert _same(tuple(got), want)
        limited += want[2]
    assert limited > 500


def test_hit_numbers_leaves_a_tilt_at_its_limit_to_the_readable_code():
    n = np.array([0.0, math.sin(0.3), math.cos(0.3)])
    angle = math.acos(float(n @ np.array([0.0, 0.0, 1.0])))
    v_in = np.array([0.0, 0.0, -3.0])
    v_out = v_in + 5.0 * n  # the exact law's normal is n
    F = 0.8
    target = flight.propagate(np.zeros(3), v_out, F)[0]
    status, *_ = fastplan.hit_numbers(
        F, np.zeros(3), v_in, target, np.array([0.0, 0.0, 1.0]), True, angle,
        math.cos(angle), math.sin(angle), 0.85, 0.02, 2.0,
    )  # fmt: skip
    assert status == 1


def _readable_arrival(planner: Planner, est: BallEstimate, owner: int | None) -> Arrival | None:
    """`Planner.predict_arrivals`' choice of racket for one ball before `fastplan.arrivals`."""
    pp = planner.params
    cands = [a for a in (planner._arrival(est, 0), planner._arrival(est, 1)) if a is not None]
    cands = [a for a in cands if a.distance <= pp.reach_m]
    if not cands:
        return None
    best = min(cands, key=lambda a: a.distance)
    kept = next((a for a in cands if a.arm == owner), None)
    if kept is not None and kept.distance <= best.distance + pp.arm_hysteresis_m:
        best = kept
    return best


def test_arrivals_kernel_chooses_the_racket_as_the_readable_code():
    pp = PlannerParams(reach_m=0.5, arm_hysteresis_m=0.1)
    planner = Planner(pp, contact_offset=0.023, ball_count=3)
    rng = np.random.default_rng(13)
    middle = 0.5 * (planner.pattern.points[0][1] + planner.pattern.points[1][1])
    chosen = [0, 0, 0]  # none, racket 0, racket 1
    kept = 0  # the owner though the other racket is nearer
    for _ in range(300):
        ests = []
        for k in range(rng.integers(0, 5)):
            p = middle + rng.normal(size=3) * [0.4, 0.2, 0.3]
            v = rng.normal(size=3) * [1.5, 0.5, 2.0]
            ests.append(BallEstimate(k, rng.uniform(0, 5), p, v, 0.002, True, None))
        owners = [rng.choice([-1, 0, 1]) for _ in ests]
        choice, numbers = fastplan.arrivals(
            np.array([e.p for e in ests]).reshape(-1, 3),
            np.array([e.v for e in ests]).reshape(-1, 3),
            np.array(owners, dtype=np.int64),
            planner._heights[0], planner.pattern.points[0],
            planner._heights[1], planner.pattern.points[1], pp.reach_m, pp.arm_hysteresis_m,
        )  # fmt: skip
        arm, lane = choice[:, 0], choice[:, 1]
        dt, p, v, dist = numbers[:, 0], numbers[:, 1:4], numbers[:, 4:7], numbers[:, 7]
        for i, est in enumerate(ests):
            want = _readable_arrival(planner, est, None if owners[i] < 0 else owners[i])
            chosen[0 if want is None else 1 + want.arm] += 1
            if want is None:
                assert arm[i] == -1
                continue
            assert arm[i] == want.arm and lane[i] == want.lane and dist[i] == want.distance
            assert est.t + float(dt[i]) == want.t
            assert np.array_equal(p[i], want.p) and np.array_equal(v[i], want.v)
            kept += _readable_arrival(planner, est, None).arm != want.arm
    assert min(chosen) > 50 and kept > 10, (chosen, kept)


@numba.njit
def _array_closest_approach(p1, v1, t1, p2, v2, t2, t_from, t_to):
    """`flight.closest_approach` as it was, on whole arrays (the specification)."""
    b1, u1 = flight.propagate(p1, v1, t_from - t1)
    b2, u2 = flight.propagate(p2, v2, t_from - t2)
    r0 = b1 - b2
    w = u1 - u2
    d = np.empty(v1.shape[0])
    for i in range(v1.shape[0]):
        r, u = r0[i], w[i]
        ww = (u[0] * u[0] + u[2] * u[2]) + u[1] * u[1]
        tau = 0.0
        if ww > 1e-12:
            tau = -((r[0] * u[0] + r[2] * u[2]) + r[1] * u[1]) / ww
        span = max(t_to[i] - t_from, 0.0)
        tau = min(max(tau, 0.0), span)
        q = r + u * tau
        d[i] = math.sqrt((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2])
    return d


def _array_clearance(
    flight_times, t_hit, p_hit, target, track, seg_track, seg_p, seg_v, seg_t, seg_until
):
    """`fastplan.room_and_clearance`'s clearance as it was, in numpy (the specification)."""
    arrive = t_hit + flight_times
    clear = np.full(flight_times.size, np.inf)
    v_out = flight.throw_velocities(p_hit, target, flight_times)
    for s in range(seg_track.size):
        if seg_track[s] == track or seg_until[s] <= t_hit:
            continue
        until = np.minimum(arrive, seg_until[s])
        d = _array_closest_approach(p_hit, v_out, t_hit, seg_p[s], seg_v[s], seg_t[s], t_hit, until)
        clear = np.minimum(clear, d)
    return clear


def test_closest_approach_and_clearance_are_the_array_versions_bit_for_bit():
    rng = np.random.default_rng(14)
    for _ in range(500):
        k, m = rng.integers(1, 20), rng.integers(1, 6)
        t_hit = rng.uniform(0.0, 10.0)
        p_hit, target = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3
        flight_times = rng.uniform(0.3, 1.5, k)
        seg_track = rng.integers(0, 4, m)
        seg_p, seg_v = rng.normal(size=(m, 3)), rng.normal(size=(m, 3)) * 2
        seg_t = t_hit + rng.uniform(-1.0, 1.0, m)
        seg_until = seg_t + rng.uniform(-0.5, 1.5, m)
        v = flight.throw_velocities(p_hit, target, flight_times)
        for s in range(m):
            until = t_hit + rng.uniform(-0.2, 1.5, k)
            want = _array_closest_approach(
                p_hit, v, t_hit, seg_p[s], seg_v[s], seg_t[s], t_hit, until
            )
            got = flight.closest_approach(
                p_hit, v, t_hit, seg_p[s], seg_v[s], seg_t[s], t_hit, until
            )
            assert np.array_equal(got, want)
        segs = (seg_track, seg_p, seg_v, seg_t, seg_until)
        _, clear = fastplan.room_and_clearance(
            flight_times, t_hit, p_hit, target, np.zeros(0), np.zeros(0), 1, *segs
        )
        assert np.array_equal(clear, _array_clearance(flight_times, t_hit, p_hit, target, 1, *segs))


@numba.njit
def _array_arrival(p, v, heights, points):
    """`fastplan.arrival` as it was, propagating the ball to each height (the specification)."""
    best = (0.0, p, v, -1, math.inf)
    for z in heights:
        dt = flight.descent_time(p, v, z)
        if dt is None:
            continue
        q, u = flight.propagate(p, v, dt)
        for k in range(points.shape[0]):
            if points[k, 2] != z:
                continue
            dx, dy = points[k, 0] - q[0], points[k, 1] - q[1]
            dist = math.sqrt(dx * dx + dy * dy)
            if best[3] < 0 or dist < best[4]:
                best = (dt, q, u, k, dist)
    return best


def test_arrival_is_the_version_that_propagates_to_each_height():
    rng = np.random.default_rng(15)
    found = 0
    for _ in range(3000):
        points = rng.normal(size=(rng.integers(1, 6), 3)) * [0.3, 0.3, 0.05]
        points[:, 2] = np.round(points[:, 2], 2)  # some share a height
        heights = np.unique(points[:, 2])
        p, v = rng.normal(size=3) * 0.5, rng.normal(size=3) * [1.0, 1.0, 3.0]
        got, want = fastplan.arrival(p, v, heights, points), _array_arrival(p, v, heights, points)
        assert _same(tuple(got), tuple(want))
        found += want[3] >= 0
    assert 500 < found < 2900


def test_without_the_arms_states_the_fast_paths_are_the_readable_ones(monkeypatch):
    """Planner.update without joint states (as the planner's own tests call it)."""
    from tests.test_planner import incoming

    pp = PlannerParams()
    mirror = Mirror(monkeypatch)
    planner = Planner(pp, contact_offset=0.023, ball_count=2)
    a = incoming(0, 0.0, 0.40, pp.left[0].position)
    b = incoming(1, 0.0, 0.45, pp.left[2].position)
    for t in np.arange(0.0, 0.47, 0.005):
        planner.update(float(t), [a, b] if t < 0.40 else [b], pp.alpha)
    assert mirror.counts["reach"] > 20 and mirror.counts["path"] > 20, mirror.counts
