"""Quintic segments and a racket's reference: the compiled readers give exactly the readable
definitions' numbers (the runs are bit-identical to them)."""

import math

import numpy as np
import pytest

from engine.planner import Path
from engine.rotations import cross
from engine.trajectory import Quintic, State, _evaluate, state_at


def _random_state(rng):
    return State(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))


def _readable_at(q, start, end, t):
    """The segment's definition: its start before t0, its end continued at constant velocity
    after t1, the polynomial between."""
    if t <= q.t0:
        return start
    if t >= q.t1:
        return State(end.p + end.v * (t - q.t1), end.v, np.zeros(3))
    return State(*_evaluate(q.coeffs, t - q.t0))


def test_a_quintic_joins_its_end_states_and_the_compiled_reader_agrees():
    rng = np.random.default_rng(4)
    for _ in range(20):
        a, b = _random_state(rng), _random_state(rng)
        q = Quintic.between(0.3, 0.3 + rng.uniform(0.05, 1.0), a, b)
        start, end = q.at(q.t0 + 1e-12), q.at(q.t1 - 1e-12)
        np.testing.assert_allclose(start.p, a.p, atol=1e-9)
        np.testing.assert_allclose(end.v, b.v, atol=1e-6)
        for t in (q.t0 - 0.1, q.t0, *rng.uniform(q.t0, q.t1, 5), q.t1, q.t1 + 0.2):
            want = _readable_at(q, a, b, t)
            p, v, _ = state_at(t, q.t0, q.t1, q.block)
            assert np.array_equal(p, want.p) and np.array_equal(v, want.v)


def test_the_reference_kernel_is_the_readable_formula_bit_for_bit():
    """n = x/‖x‖, ṅ = (ẋ − n (n·ẋ))/‖x‖, ω = n × ṅ, from the segment in force."""
    rng = np.random.default_rng(5)
    path = Path.holding(0.0, rng.normal(size=3), np.array([0.0, 0.0, 1.0]))
    end = 0.0
    for _ in range(3):
        end += rng.uniform(0.1, 0.5)
        normal = State(rng.normal(size=3), rng.normal(size=3), np.zeros(3))
        path.then(end, _random_state(rng), normal)
    for t in np.linspace(-0.1, end + 0.3, 57):
        ps, ns = path.state(t)
        m = float(np.linalg.norm(ns.p))
        n = ns.p / m
        n_dot = (ns.v - n * float(n @ ns.v)) / m
        ref = path.reference(t)
        for got, want in ((ref.p, ps.p), (ref.v, ps.v), (ref.n, n), (ref.omega, cross(n, n_dot))):
            assert np.array_equal(got, want)


def test_the_peaks_of_a_rest_to_rest_move_are_the_closed_form_ones():
    """A rest-to-rest quintic over distance d in T peaks at 15/8 d/T (at T/2, a sample) and
    10/√3 d/T² (between samples: within 1 %), along the move."""
    d, T = np.array([0.3, -0.2, 0.1]), 0.4
    q = Quintic.between(1.0, 1.0 + T, State.at_rest(np.zeros(3)), State.at_rest(d))
    speed, accel = q.peaks()
    dist = float(np.linalg.norm(d))
    assert speed == pytest.approx(15 / 8 * dist / T, rel=1e-12)
    assert float(np.linalg.norm(accel)) == pytest.approx(10 / np.sqrt(3) * dist / T**2, rel=0.01)
    assert abs(float(accel @ d)) == pytest.approx(float(np.linalg.norm(accel)) * dist, rel=1e-9)


def test_the_compiled_hit_path_is_the_chain_of_quintics_bit_for_bit():
    """`_hit_segments` makes the four segments a held state and three `Path.then` steps make
    (approach, follow-through, back to rest), times and blocks to the bit."""
    from engine.planner import _hit_segments

    rng = np.random.default_rng(6)
    zero = np.zeros(3)
    for _ in range(50):
        ps, ns = _random_state(rng), _random_state(rng)
        t = rng.uniform(0.0, 10.0)
        t_hit = t + rng.choice(
            [rng.uniform(-0.1, 0.0), rng.uniform(0.0, 1e-6), rng.uniform(0.05, 1)]
        )
        hit, n = rng.normal(size=3), rng.normal(size=3)
        v_normal, follow, rest_time = rng.uniform(-2, 2), rng.uniform(0.0, 0.2), rng.uniform(0.1, 1)
        p_rest, n_rest = rng.normal(size=3), rng.normal(size=3)
        path = Path.of([Quintic.between(t, t, ps, ps)], [Quintic.between(t, t, ns, ns)])
        v_hit = v_normal * n
        path.then(t_hit, State(hit, v_hit, zero), State.at_rest(n))
        path.then(t_hit + follow, State(hit + v_hit * follow, v_hit, zero), State.at_rest(n))
        path.then(t_hit + follow + rest_time, State.at_rest(p_rest), State.at_rest(n_rest))
        times, position, normal = _hit_segments(
            t, ps.p, ps.v, ps.a, ns.p, ns.v, ns.a, t_hit, hit, v_normal, n, follow, p_rest,
            n_rest, rest_time,
        )  # fmt: skip
        assert times.tolist() == [[q.t0, q.t1] for q in path.position]
        assert [q.t1 for q in path.normal] == [q.t1 for q in path.position]
        for k in range(4):
            assert np.array_equal(position[k], path.position[k].block)
            assert np.array_equal(normal[k], path.normal[k].block)


def test_the_peaks_kernel_is_the_sampled_readers_bit_for_bit():
    """`_peaks` gives what :func:`_evaluate` at each of the samples gives (its definition)."""
    from engine.trajectory import _SAMPLES, _peaks

    rng = np.random.default_rng(7)
    for _ in range(200):
        q = Quintic.between(0.0, rng.uniform(1e-6, 1.0), _random_state(rng), _random_state(rng))
        speed, largest, accel = -1.0, -1.0, np.zeros(3)
        for s in _SAMPLES:
            _, v, a = _evaluate(q.coeffs, s * q.duration)
            speed = max(speed, math.sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]))
            norm = math.sqrt((a[0] * a[0] + a[1] * a[1]) + a[2] * a[2])
            if norm > largest:
                largest, accel = norm, a
        got_speed, got_accel = _peaks(q.coeffs, q.duration)
        assert got_speed == speed and np.array_equal(got_accel, accel)
