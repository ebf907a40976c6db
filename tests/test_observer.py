"""The observer: filtered estimates from noisy, late, unlabelled detections."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from engine.flight import GRAVITY, discrete_model, propagate
from engine.impact import rebound
from engine.observer import (
    _H,
    Observer,
    RacketHistory,
    _associate,
    _blade_crossing,
    _duplicates,
    _extrapolate,
    _first_crossing,
    _kalman_predict,
    _kalman_update,
    _mahalanobis,
)
from engine.params import ObserverParams, Params, VisionParams, with_value
from engine.simulation import Simulation
from engine.vision import Camera

DT = 0.001


def make_observer(params: ObserverParams | None = None) -> Observer:
    return Observer(
        params or ObserverParams(),
        alpha=0.85,
        ball_radius=0.02,
        blade_radius=0.075,
        blade_half_thickness=0.003,
    )


def fly(balls, seconds, vision: VisionParams, observer: Observer, seed=0):
    """Free flight of balls (p0, v0); camera → observer. Yields (t, truth, detections)."""
    cam = Camera(vision, np.random.default_rng(seed))
    frames_seen = []
    for k in range(int(seconds / DT)):
        t = k * DT
        truth = np.array([propagate(p, v, t)[0] for p, v in balls])
        if cam.due(t):
            cam.capture(t, truth)
        for fr in cam.deliver(t):
            observer.on_frame(fr.t_capture, fr.points)
            frames_seen.append(fr)
            yield t, fr
    return frames_seen


def test_filter_estimate_beats_the_raw_detections():
    p0, v0 = np.array([0.5, 0.3, 0.5]), np.array([0.1, -0.8, 3.0])
    vision = VisionParams()
    obs = make_observer()
    est_err, det_err, vel_err = [], [], []
    for _t, fr in fly([(p0, v0)], 0.5, vision, obs):
        true_p, true_v = propagate(p0, v0, fr.t_capture)
        if fr.t_capture < 0.1 or len(fr.points) == 0:
            continue
        (est,) = obs.estimates(fr.t_capture)
        est_err.append(np.linalg.norm(est.p - true_p))
        det_err.append(np.linalg.norm(fr.points[0] - true_p))
        vel_err.append(np.linalg.norm(est.v - true_v))
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert len(est_err) > 50
    assert rms(est_err) < 0.6 * rms(det_err), (rms(est_err), rms(det_err))
    assert rms(vel_err) < 0.1  # m/s, from position detections only


def test_estimate_is_extrapolated_to_now_despite_latency():
    p0, v0 = np.array([0.5, 0.3, 0.5]), np.array([0.0, -0.8, 3.0])
    vision = VisionParams(latency_s=0.03)
    obs = make_observer()
    errs, stale = [], []
    for t, fr in fly([(p0, v0)], 0.4, vision, obs):
        if t < 0.15:
            continue
        (est,) = obs.estimates(t)  # the present, 30 ms after the newest detection
        truth = propagate(p0, v0, t)[0]
        errs.append(np.linalg.norm(est.p - truth))
        stale.append(np.linalg.norm(fr.points[0] - truth))
    assert max(errs) < 0.01
    assert np.mean(errs) < 0.2 * np.mean(stale)


def test_unlabelled_detections_of_three_balls_give_three_consistent_tracks():
    balls = [
        (np.array([0.45, 0.25, 0.45]), np.array([0.0, -0.8, 2.9])),
        (np.array([0.55, -0.25, 0.70]), np.array([0.0, 0.8, 1.0])),
        (np.array([0.65, 0.20, 0.90]), np.array([0.0, -0.7, 0.0])),
    ]
    vision = VisionParams(dropout=0.1)
    obs = make_observer()
    owner: dict[int, int] = {}
    for _t, fr in fly(balls, 0.4, vision, obs, seed=5):
        ests = obs.estimates(fr.t_capture)
        for e in ests:
            truth = [np.linalg.norm(e.p - propagate(p, v, fr.t_capture)[0]) for p, v in balls]
            nearest = int(np.argmin(truth))
            assert truth[nearest] < 0.01
            assert owner.setdefault(e.track, nearest) == nearest  # a track never swaps balls
    assert len(obs.estimates(0.4)) == 3
    assert sorted(owner.values()) == [0, 1, 2]


def post_impact_error(impact_mode: str, seconds=12.0, seed=4):
    """Mean velocity error of the estimate in the 60 ms after each racket hit (juggling one
    ball in the full simulation, default noise and latency)."""
    params = with_value(Params(), "observer.impact", impact_mode)
    sim = Simulation(params, seed=seed)
    errors = []
    last_hits = 0
    t_hit = None
    while sim.time < seconds:
        sim.step()
        if sim.metrics.hits > last_hits:
            last_hits = sim.metrics.hits
            t_hit = sim.time
        if t_hit is not None and sim.time - t_hit < 0.06 and sim.world.active[0]:
            ests = sim.observer.estimates(sim.time)
            v_true = sim.world.ball_velocity(0)
            if ests:
                errors.append(min(np.linalg.norm(e.v - v_true) for e in ests))
            else:
                errors.append(np.linalg.norm(v_true))  # no estimate at all: as bad as it gets
    return float(np.mean(errors)), sim


def test_modelled_impacts_track_better_than_reinitialising():
    model, sim_model = post_impact_error("model")
    reinit, _ = post_impact_error("reinit")
    assert sim_model.observer.impacts_modelled > 10
    print(f"velocity error after an impact: model {model:.3f} m/s, reinit {reinit:.3f} m/s")
    assert model < 0.5 * reinit


@pytest.mark.parametrize("dropout", [0.3, 0.6])
def test_tracks_survive_dropouts(dropout):
    """One ball, a camera that misses it often: one track throughout, and it stays on the ball
    through the frames that saw nothing."""
    p0, v0 = np.array([0.5, 0.3, 0.5]), np.array([0.1, -0.8, 3.0])
    obs = make_observer()
    ids, errors, missed = set(), [], 0
    for _t, fr in fly([(p0, v0)], 0.5, VisionParams(dropout=dropout), obs, seed=1):
        ests = obs.estimates(fr.t_capture, confirmed_only=False)
        ids |= {e.track for e in ests}
        if fr.t_capture > 0.1:
            (est,) = ests
            errors.append(np.linalg.norm(est.p - propagate(p0, v0, fr.t_capture)[0]))
            missed += len(fr.points) == 0
    assert len(ids) == 1
    assert missed > 0.2 * len(errors)  # the dropouts happened
    assert max(errors) < 0.01  # within a centimetre of the truth, seen or not


def test_observer_measures_the_worlds_alpha_and_can_learn_it():
    params = with_value(Params(), "world.alpha", 0.765)  # the model still says 0.85
    sim = Simulation(params, seed=2)
    sim.run(12.0)
    measured = sim.summary()["alpha"]
    assert measured["model"] == 0.85  # not learning by default
    assert measured["measured"] == pytest.approx(0.765, abs=0.015)
    learning = Simulation(with_value(params, "observer.alpha_learning_rate", 0.3), seed=2)
    learning.run(12.0)
    assert learning.summary()["alpha"]["model"] == pytest.approx(0.765, abs=0.02)
    assert learning.planner.alpha == learning.observer.alpha


def test_compiled_filter_steps_are_filterpys_to_the_bit():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.x = rng.normal(size=6) * 10 ** rng.uniform(-2, 1)
        A = rng.normal(size=(6, 6)) * 10 ** rng.uniform(-3, 0)
        kf.P = A @ A.T + np.eye(6) * 1e-9
        kf.H = _H
        F, B = discrete_model(rng.uniform(1e-4, 0.05))
        Q = np.diag(rng.uniform(0.0, 1e-3, size=6))
        R = np.eye(3) * 10 ** rng.uniform(-8, -2)
        z = kf.x[:3] + rng.normal(size=3) * 10 ** rng.uniform(-4, 0)
        x, P = _kalman_predict(kf.x, kf.P, F, B, Q, GRAVITY)
        kf.predict(u=GRAVITY, B=B, F=F, Q=Q)
        assert np.array_equal(x, kf.x) and np.array_equal(P, kf.P)
        x, P = _kalman_update(x, P, z, _H, R)
        kf.update(z, R=R)
        assert np.array_equal(x, kf.x) and np.array_equal(P, kf.P)


def test_compiled_gating_distances_are_numpys_to_the_bit():
    rng = np.random.default_rng(5)
    for _ in range(500):
        t, n = rng.integers(1, 5), rng.integers(1, 6)
        A = rng.normal(size=(t, 3, 3)) * 10 ** rng.uniform(-3, -1)
        S = A @ A.transpose(0, 2, 1) + np.eye(3) * 1e-6
        centres = rng.normal(size=(t, 3))
        points = centres[0] + rng.normal(size=(n, 3)) * 0.05
        m2 = _mahalanobis(points, centres, S)
        for k in range(t):  # the observer's numpy gating, track by track
            d = points - centres[k]
            assert np.array_equal(m2[k], np.einsum("ij,jk,ik->i", d, np.linalg.inv(S[k]), d))


def test_compiled_duplicates_are_the_numpy_norms_decisions():
    rng = np.random.default_rng(6)
    for _ in range(500):
        x = rng.normal(size=(rng.integers(2, 6), 6)) * 0.05
        dist, speed = rng.uniform(0.0, 0.15, size=2)
        kept = []
        for i in range(len(x)):
            if not any(
                np.linalg.norm(x[i, :3] - x[j, :3]) < dist
                and np.linalg.norm(x[i, 3:] - x[j, 3:]) < speed
                for j in kept
            ):
                kept.append(i)
        assert np.flatnonzero(~_duplicates(x, dist, speed)).tolist() == kept


def test_one_search_over_both_rackets_finds_each_rackets_own_first_crossing():
    """_first_crossing (one call for every racket) returns the earliest of the crossings
    _blade_crossing finds racket by racket, the first racket on a tie, and none when no
    racket is met."""
    rng = np.random.default_rng(4)
    found = 0
    for trial in range(40):
        hist = RacketHistory(2)
        centres = rng.normal([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]], 0.02, (2, 3))
        rise = rng.uniform(0.2, 1.0, 2)  # blades rising into a falling ball's path
        for k in range(300):
            t = k * DT
            for a in range(2):
                hist.t[k] = t
                hist.p[a, k] = centres[a] + [0.0, 0.0, rise[a] * t]
                hist.n[a, k] = [0.0, 0.0, 1.0]
                hist.v[a, k] = [0.0, 0.0, rise[a]]
            hist.i += 1
        side = trial % 3  # above the left racket, the right one, or neither
        x = centres[side][0] if side < 2 else 0.0
        p = np.array([x + rng.normal(0.0, 0.02), 0.0, 0.25])
        v = np.array([0.0, 0.0, -1.0])
        args = (0.075, 0.023, 3.0)
        per_racket = [
            _blade_crossing(p, v, 0.0, 0.29, hist.t, hist.p[a], hist.n[a], hist.v[a], hist.i, *args)
            for a in range(2)
        ]
        hits = [(hist.t[k], a, k) for a, k in enumerate(per_racket) if k >= 0]
        want = (min(hits)[1], min(hits)[2]) if hits else (-1, -1)
        got = _first_crossing(p, v, 0.0, 0.29, hist.t, hist.p, hist.n, hist.v, hist.i, *args)
        assert tuple(got) == want
        found += bool(hits)
    assert 20 <= found < 40  # both cases occur


def test_the_compiled_extrapolation_is_the_readable_chain_bit_for_bit():
    """_extrapolate (one kernel per estimate) equals the chain it replaces: the observer's
    racket search, eq. (1) to the crossing, eq. (3) there, eq. (1) on to the present."""
    rng = np.random.default_rng(8)
    obs = make_observer()
    h = obs.rackets
    for k in range(400):  # a rising left racket under the balls, a still right one
        h.t[k] = k * DT
        h.p[0, k] = [0.3, 0.0, 0.4 * k * DT]
        h.p[1, k] = [-0.3, 0.0, 0.0]
        h.n[:, k] = [0.0, 0.0, 1.0]
        h.v[0, k] = [0.0, 0.0, 0.4]
        h.i += 1
    crossed = 0
    for _ in range(60):
        x = np.r_[rng.normal([0.3, 0.0, 0.3], [0.05, 0.05, 0.02]), rng.normal([0, 0, -1.5], 0.2)]
        t0, t = 0.0, rng.uniform(0.1, 0.39)
        p, v, t0_now = x[:3], x[3:], t0
        hit = obs._find_impact(p, v, t0, t)
        if hit is not None:
            t_hit, _a, n, v_r = hit
            p, v = propagate(p, v, t_hit - t0)
            v = rebound(v, v_r, n, obs.alpha)
            t0_now = t_hit
            crossed += 1
        p, v = propagate(p, v, t - t0_now)
        bound = obs.params.racket_speed_bound
        args = (h.t, h.p, h.n, h.v, h.i, obs.blade_radius, obs.contact_offset, bound)
        got_p, got_v, got_t = _extrapolate(x, t0, t, True, obs.alpha, *args)
        assert np.array_equal(got_p, p) and np.array_equal(got_v, v)
        assert got_t == hit[0] if hit is not None else np.isnan(got_t)
    assert 10 < crossed < 60  # both cases occur


def test_the_compiled_association_takes_the_readable_nearest_pairs_first():
    """_associate gives the pairs the readable rule gives: every (track, detection) pair
    inside the gate, sorted by (distance, track, detection), taken greedily, each track and
    detection once (with ties, duplicated tracks and more detections than tracks)."""
    rng = np.random.default_rng(12)
    for trial in range(300):
        nt, nd = rng.integers(1, 6), rng.integers(1, 7)
        centres = rng.normal(0.0, 0.05, (nt, 3))
        if trial % 4 == 0 and nt > 1:
            centres[1] = centres[0]  # two tracks on one ball: equal distances
        points = np.vstack([centres[rng.integers(nt)] + rng.normal(0, 0.01, 3) for _ in range(nd)])
        A = rng.normal(0.0, 0.01, (nt, 3, 3))
        S = A @ A.transpose(0, 2, 1) + np.eye(3) * 1e-4
        gate2 = 9.0
        m2 = _mahalanobis(points, centres, S)
        pairs = sorted((m2[t, d], t, d) for t, d in zip(*np.nonzero(m2 <= gate2), strict=True))
        want, used_t, used_d = [], set(), set()
        for _, t, d in pairs:
            if t not in used_t and d not in used_d:
                used_t.add(t)
                used_d.add(d)
                want.append((t, d))
        tracks, dets = _associate(points, centres, S, gate2)
        assert list(zip(tracks.tolist(), dets.tolist(), strict=True)) == want
