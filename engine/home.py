"""A home pose for any robot: joint angles that put each blade where the planner starts.

Per arm, the target is the middle nominal impact point b of its row (``planner.left`` /
``planner.right``) with its nominal normal n: the blade centre at b − (ball radius + half the
blade thickness)·n (where the ball's centre is at contact) and the blade normal along n; the
spin about the normal is free. The solve uses the controller's own kinematics (the
:class:`~engine.kinematics.ArmState` Jacobian at the blade centre, from a DART world of the
preset, so the racket mount ``racket_xyz``/``racket_rpy`` is part of it): damped least squares
on the five task rows, with the manipulability gradient √det(JJᵀ) in the task's null space,
joints kept ``margin`` inside their limits, from several seeds (the preset's home, the middle
of the joint ranges, random ones); of the seeds that reach the target, the one with the
highest manipulability wins.

    result = find_home(params)            # builds a world of its own
    params = with_homes(params, result)   # the tree with robot.left.home / robot.right.home

Only the thread that calls it touches the world it builds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .files import FileAccess
from .kinematics import manipulability_and_gradient
from .params import ParamError, Params, with_value
from .rotations import normal_error

SIDES = ("left", "right")


class HomeError(ParamError):
    """No pose within the joint limits reaches an arm's target (the message says how close
    the best came)."""


@dataclass(frozen=True)
class HomeOptions:
    """How hard the solve tries; the defaults suit every shipped robot."""

    seeds: int = 12
    """starting points per arm (the preset's home and the middle of the ranges among them)"""
    iterations: int = 400
    """damped least-squares steps per seed"""
    damping: float = 1e-3
    """λ² of the damped pseudo-inverse"""
    manipulability_gain: float = 0.5
    """step along the manipulability gradient, in the task's null space"""
    margin_rad: float | None = None
    """distance kept from every joint limit; None: twice controller.joint_margin_rad"""
    centred: float = 0.8
    """poses with every joint within this fraction of its half-range from its middle are
    preferred (the highest manipulability among them wins; among all only if none is): the
    gradient alone drives a joint to its limit for a few percent more of √det(JJᵀ)"""
    position_tol_m: float = 1e-4
    angle_tol_deg: float = 0.05
    seed: int = 0
    """random seed of the starting points"""


@dataclass(frozen=True)
class ArmHome:
    """The pose found for one arm and how well it does."""

    side: str
    q: tuple[float, ...]
    position_error_m: float
    angle_error_deg: float
    manipulability: float
    converged: int
    """seeds that reached the target"""
    target: tuple[float, ...]
    """blade centre aimed at [m]"""
    normal: tuple[float, ...]


def targets(params: Params) -> list[tuple[np.ndarray, np.ndarray]]:
    """(blade centre [m], unit normal) of each arm: its middle nominal point, less the
    contact offset along the nominal normal."""
    offset = params.world.ball_radius_m + params.robot.racket.blade_thickness_m / 2
    out = []
    for side in SIDES:
        points = getattr(params.planner, side)
        point = points[len(points) // 2]
        n = np.asarray(point.normal, float)
        n = n / np.linalg.norm(n)
        out.append((np.asarray(point.position, float) - offset * n, n))
    return out


def _errors(state, p_target: np.ndarray, n_target: np.ndarray) -> tuple[float, float]:
    c = float(np.clip(state.normal @ n_target, -1.0, 1.0))
    return float(np.linalg.norm(p_target - state.p_racket)), float(np.degrees(np.arccos(c)))


def _solve_seed(arm, q0, p_t, n_t, lo, hi, opts: HomeOptions, null_gain: float):
    q = np.clip(q0, lo, hi)
    eye = np.eye(len(q))
    for _ in range(opts.iterations):
        arm.set_positions(q)
        s = arm.read_state()
        n = s.normal
        e = np.r_[p_t - s.p_racket, 2.0 * normal_error(n, n_t)]
        P = np.eye(3) - np.outer(n, n)  # the spin about the normal is free
        A = np.vstack([s.J[:3], P @ s.J[3:]])
        AAt = A @ A.T + opts.damping * np.eye(6)
        A_pinv = A.T @ np.linalg.solve(AAt, np.eye(6))
        dq = A_pinv @ e
        if null_gain > 0.0:
            _, grad = manipulability_and_gradient(np.ascontiguousarray(s.J))
            dq += (eye - A_pinv @ A) @ (null_gain * grad)
        step = np.max(np.abs(dq))
        if step > 0.3:
            dq *= 0.3 / step
        q_new = np.clip(q + dq, lo, hi)
        if np.max(np.abs(q_new - q)) < 1e-9:
            break
        q = q_new
    arm.set_positions(q)
    return q, arm.read_state()


def solve_arm(arm, side: str, p_t, n_t, margin: float, opts: HomeOptions, rng) -> ArmHome:
    """The best pose of one :class:`~engine.robot.DartArm` for one target."""
    lo = arm.q_min + margin
    hi = arm.q_max - margin
    if np.any(lo >= hi):
        i = int(np.argmax(lo >= hi))
        raise HomeError(f"robot.{side}.home.{i}", f"the joint's range is narrower than 2×{margin}")
    seeds = [np.clip(arm.home, lo, hi), (lo + hi) / 2]
    while len(seeds) < opts.seeds:
        seeds.append(rng.uniform(lo, hi))
    best: ArmHome | None = None
    best_rank = (False, 0.0)
    closest: tuple[float, float] | None = None
    converged = 0
    for q0 in seeds:
        q, _ = _solve_seed(arm, q0, p_t, n_t, lo, hi, opts, opts.manipulability_gain)
        q, s = _solve_seed(arm, q, p_t, n_t, lo, hi, opts, 0.0)  # polish on the task alone
        dp, da = _errors(s, p_t, n_t)
        if closest is None or dp + 1e-3 * da < closest[0] + 1e-3 * closest[1]:
            closest = (dp, da)
        if dp > opts.position_tol_m or da > opts.angle_tol_deg:
            continue
        converged += 1
        m = float(manipulability_and_gradient(np.ascontiguousarray(s.J))[0])
        centre, half = (arm.q_min + arm.q_max) / 2, (arm.q_max - arm.q_min) / 2
        rank = (float(np.max(np.abs(q - centre) / half)) <= opts.centred, m)
        if best is None or rank > best_rank:
            best_rank = rank
            best = ArmHome(
                side,
                tuple(round(float(x), 5) for x in q),
                dp,
                da,
                m,
                0,
                tuple(float(x) for x in p_t),
                tuple(float(x) for x in n_t),
            )
    if best is None:
        dp, da = closest or (float("nan"), float("nan"))
        raise HomeError(
            f"robot.{side}.home",
            f"no pose {margin:.3f} rad inside the joint limits puts the blade at "
            f"{np.round(p_t, 4).tolist()} with normal {np.round(n_t, 3).tolist()}: the best of "
            f"{len(seeds)} seeds is {dp * 1000:.1f} mm and {da:.2f}° away (move the robot's "
            "mount or the nominal impact points, or the racket on the tip)",
        )
    # the rounded angles are what gets written: measure those
    arm.set_positions(np.array(best.q))
    dp, da = _errors(arm.read_state(), p_t, n_t)
    return replace(best, position_error_m=dp, angle_error_deg=da, converged=converged)


def find_home(
    params: Params, access: FileAccess | None = None, options: HomeOptions | None = None
) -> list[ArmHome]:
    """Home poses of both arms for ``params`` (raises :class:`HomeError` or ParamError)."""
    from .world import World  # DART only when asked

    opts = options or HomeOptions()
    margin = (
        opts.margin_rad if opts.margin_rad is not None else 2 * params.controller.joint_margin_rad
    )
    world = World(params, access, check_home=False)
    rng = np.random.default_rng(opts.seed)
    out = []
    for arm, side, (p_t, n_t) in zip(world.arms, SIDES, targets(params), strict=True):
        out.append(solve_arm(arm, side, p_t, n_t, margin, opts, rng))
    return out


def with_homes(params: Params, homes: list[ArmHome]) -> Params:
    """``params`` with each arm's ``home`` set to the pose found (validated as a tree)."""
    for h in homes:
        params = with_value(params, f"robot.{h.side}.home", list(h.q))
    return params
