"""Quintic segments and a racket's reference: the compiled readers give exactly the readable
definitions' numbers (the runs are bit-identical to them)."""

import numpy as np
import pytest

from engine.planner import Path
from engine.rotations import cross
from engine.trajectory import Quintic, State, segment_at


def _random_state(rng):
    return State(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))


def test_a_quintic_joins_its_end_states_and_the_compiled_reader_agrees():
    rng = np.random.default_rng(4)
    for _ in range(20):
        a, b = _random_state(rng), _random_state(rng)
        q = Quintic.between(0.3, 0.3 + rng.uniform(0.05, 1.0), a, b)
        start, end = q.at(q.t0 + 1e-12), q.at(q.t1 - 1e-12)
        np.testing.assert_allclose(start.p, a.p, atol=1e-9)
        np.testing.assert_allclose(end.v, b.v, atol=1e-6)
        for t in (q.t0 - 0.1, q.t0, *rng.uniform(q.t0, q.t1, 5), q.t1, q.t1 + 0.2):
            want = q.at(t)
            p, v = segment_at(t, q.t0, q.t1, q.block)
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
