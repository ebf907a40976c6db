"""What crosses the thread boundary between the engine and everything else.

A :class:`Snapshot` (what the dashboard draws) and a :class:`Status` (what the status line and
scripts read) are frozen copies taken by the engine thread between ticks: plain numbers and
read-only arrays, no DART object and nothing the engine will change later. Readers in other
threads may keep them as long as they like.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def frozen_array(a: np.ndarray | list | tuple) -> np.ndarray:
    """A read-only copy."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class VisualShape:
    """A drawable shape fixed to one of the world's bodies (static description)."""

    body: int
    """index into Snapshot.body_transforms"""
    kind: str
    """'box', 'cylinder', 'sphere' or 'mesh'"""
    size: tuple[float, ...]
    """box: (x, y, z); cylinder: (radius, height); sphere: (radius,); mesh: its scale (x, y, z),
    already applied to ``vertices``"""
    offset: np.ndarray
    """4×4 transform of the shape in its body's frame (read-only)"""
    color: tuple[float, float, float]
    vertices: np.ndarray | None = None
    """mesh: (n, 3) float32 vertices in the shape's frame, scaled (read-only)"""
    faces: np.ndarray | None = None
    """mesh: (m, 3) uint32 triangles (read-only)"""
    mesh_key: str = ""
    """mesh: the same for every shape drawing the same vertices (file, scale, part), so a
    view can draw them as instances of one mesh"""


@dataclass(frozen=True)
class PlanView:
    """A racket's planned hit, as drawn."""

    track: int
    t_hit: float
    ball_hit: np.ndarray
    """ball centre at the impact [m]"""
    v_out: np.ndarray
    """wanted ball velocity just after [m/s]"""
    normal: np.ndarray
    """racket normal at the impact"""
    flight_time: float
    """flight time of the throw [s]"""


@dataclass(frozen=True)
class PathView:
    """A tracked ball's predicted free flight: from (p, v) at the snapshot's time, for
    ``duration`` [s] (up to its planned hit, else down to the impact height)."""

    track: int
    p: np.ndarray
    v: np.ndarray
    duration: float


@dataclass(frozen=True)
class ArmView:
    """One arm's part of a snapshot."""

    plan: PlanView | None
    reference: np.ndarray
    """the racket's reference position now [m]"""
    manipulability: float
    nu1: float
    nu2: float
    qp_us: float
    position_error: float
    limit_ratios: dict[str, float]
    """this tick's largest ratio of a joint's commanded velocity, acceleration, jerk (and
    torque, torque-driven) to its limit"""
    normal_error: float = 0.0
    """angle between the blade normal and its reference normal [rad] (what k₁ of the
    orientation task acts on, as ``position_error`` [m] is for the position task)"""


@dataclass(frozen=True)
class Snapshot:
    """Everything the dashboard draws, copied out of the engine at one instant."""

    t: float
    body_transforms: np.ndarray
    """(bodies, 4, 4) world transforms, robot bodies first, then one per ball"""
    ball_positions: np.ndarray
    ball_active: np.ndarray
    paths: tuple[PathView, ...]
    """the observer's confirmed tracks and where each is predicted to go"""
    arms: tuple[ArmView, ...]
    hits: int
    hits_per_arm: tuple[int, ...]
    drops: int
    consecutive: int
    max_consecutive: int
    qp_failures: int
    limit_overs: dict[str, int]
    """control ticks so far in which some joint was over its limit, per kind"""
    limit_fallbacks: int
    """control ticks in which some joint had to brake because not every limit could be met"""
    ticks: int
    last_impact_error_mm: float | None
    warning: str
    pattern_flight_time: float
    world_version: int
    """changes whenever the world is rebuilt (its bodies and shapes may differ)"""
    shapes: tuple[VisualShape, ...]
    """the drawable shapes of this world (the same tuple while the world is the same)"""
    robot_warnings: tuple[str, ...] = ()
    """what loading this world's robot had to say (held joints, a 6-joint arm, ...)"""
    last_landing_error_mm: float | None = None
    """horizontal distance between where the last hit's ball arrived and where its throw was
    aimed [mm] (None if that ball's previous throw was not aimed at this racket)"""
    balls_waiting: int = 0
    """balls out of play that are scheduled to (re-)enter the pattern"""


@dataclass(frozen=True)
class Status:
    """The engine's state, published by its thread with every snapshot and command."""

    state: str
    """'running', 'paused' or 'error'"""
    sim_time: float
    real_time_factor: float
    speed: float
    error: str
    pending_reset: tuple[str, ...]
    """changed keys that take effect at the next reset"""
    steps_left: int = 0
    """ticks of a Step command still to run"""
