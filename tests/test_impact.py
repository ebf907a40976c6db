"""Impacts in DART follow the report's eq. (3)."""

import numpy as np
import pytest

from engine import impact
from engine.flight import GRAVITY
from engine.params import Params, with_value
from engine.world import World


def bounce(world: World, arm: int, v_in: np.ndarray, dq: np.ndarray, alpha: float):
    """Throw a ball at the racket's centre while the arm moves at ``dq``; return the ball's
    velocity just before and after the contact, and the racket's velocity and normal."""
    a = world.arms[arm]
    world.reset()
    # let the racket reach its steady velocity before the ball arrives
    for _ in range(5):
        world.command(arm, dq)
        world.step()
    state = a.read_state()
    n = state.normal
    offset = world.radius + 0.003
    lead = 0.02  # s before contact
    # where the blade centre will be in `lead` seconds (uniform motion is close enough)
    target = state.p_racket + state.v_racket * lead + offset * n
    p0 = target - v_in * lead - 0.5 * GRAVITY * lead**2
    world.place_ball(0, p0, v_in)
    for _ in range(200):
        world.command(arm, dq)
        v_before = world.ball_velocity(0).copy()
        contacts = world.step()
        if any(c.ball == 0 and c.arm == arm for c in contacts):
            s = a.read_state()
            return v_before, world.ball_velocity(0).copy(), s.v_racket, s.normal
    raise AssertionError("the ball never touched the racket")


@pytest.mark.parametrize("alpha", [0.85, 0.6])
def test_dart_impact_matches_eq3_within_one_percent(alpha):
    params = with_value(Params(), "world.alpha", alpha)
    world = World(params)
    rng = np.random.default_rng(3)
    worst = 0.0
    cases = 0
    for arm in (0, 1):
        for speed in (2.0, 3.0, 4.5):
            for angle_deg in (0.0, 15.0, 30.0):
                for joint_speed in (0.0, 0.6):
                    # incoming direction tilted by `angle` from the racket's anti-normal
                    n = world.arms[arm].read_state().normal
                    perp = np.cross(n, rng.normal(size=3))
                    perp /= np.linalg.norm(perp)
                    ang = np.radians(angle_deg)
                    v_in = speed * (-n * np.cos(ang) + perp * np.sin(ang))
                    dq = np.zeros(7)
                    dq[1] = joint_speed  # shoulder pitch moves the racket
                    vb, va, vr, nr = bounce(world, arm, v_in, dq, alpha)
                    # eq. (3) on the velocity the ball had at the contact (gravity acts
                    # during the step too)
                    expected = impact.rebound(vb + GRAVITY * world.dt, vr, nr, alpha)
                    err = np.linalg.norm(va - expected) / np.linalg.norm(expected)
                    worst = max(worst, err)
                    cases += 1
    print(f"worst relative deviation {worst:.5f} over {cases} impacts")
    assert cases == 36
    assert worst < 0.01, f"worst relative deviation from eq. (3): {worst:.4f}"


def test_racket_normal_speed_inverts_eq3():
    rng = np.random.default_rng(0)
    for _ in range(50):
        v_in = rng.normal(size=3)
        v_out = rng.normal(size=3)
        for law in (impact.normal_exact, impact.normal_eq4):
            n = law(v_in, v_out)
            vn = impact.racket_normal_speed(v_in, v_out, n, 0.8)
            got = impact.rebound(v_in, vn * n, n, 0.8)
            assert got @ n == pytest.approx(v_out @ n, abs=1e-12)
        # the exact law reproduces the whole outgoing velocity
        n = impact.normal_exact(v_in, v_out)
        vn = impact.racket_normal_speed(v_in, v_out, n, 0.8)
        np.testing.assert_allclose(impact.rebound(v_in, vn * n, n, 0.8), v_out, atol=1e-12)


def test_eq4_is_the_mirror_bisector():
    v_in = np.array([0.8, 0.0, -3.0])
    v_out = np.array([-0.8, 0.0, 3.0])
    # equal speeds: both laws agree
    np.testing.assert_allclose(impact.normal_eq4(v_in, v_out), impact.normal_exact(v_in, v_out))
    # a vertical ball sent off at 20°: the bisector tilts the racket by 10°
    v_in = np.array([0.0, 0.0, -3.0])
    v_out = 3.0 * np.array([np.sin(np.radians(20)), 0.0, np.cos(np.radians(20))])
    n = impact.normal_eq4(v_in, v_out)
    assert np.degrees(np.arccos(n[2])) == pytest.approx(10.0)


def test_the_rebound_jacobian_is_the_derivative_of_eq3():
    rng = np.random.default_rng(3)
    for _ in range(10):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        v, vr, alpha = rng.normal(size=3), rng.normal(size=3), rng.uniform(0.2, 1.0)
        eps = 1e-6
        fd = np.array(
            [
                (
                    impact.rebound(v + eps * e, vr, n, alpha)
                    - impact.rebound(v - eps * e, vr, n, alpha)
                )
                / (2 * eps)
                for e in np.eye(3)
            ]
        ).T
        np.testing.assert_allclose(impact.rebound_jacobian(n, alpha), fd, atol=1e-8)
        # tangential velocity kept, normal velocity from eq. (3)
        out = impact.rebound(v, vr, n, alpha)
        np.testing.assert_allclose(out - (out @ n) * n, v - (v @ n) * n, atol=1e-12)
        assert out @ n == pytest.approx(v @ n + (1 + alpha) * (vr @ n - v @ n))
