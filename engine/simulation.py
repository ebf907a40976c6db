"""The deterministic simulation: world → camera → observer → planner → controllers → world.

``Simulation`` owns one of each and advances them one world tick at a time. It is not
thread-safe; the background runner (engine.runner) owns one and feeds it parameter changes
between ticks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .controller import ArmController, ControlInfo
from .launcher import Launcher
from .metrics import HitEvent, Metrics
from .observer import BallEstimate, Observer
from .params import Params, changed_keys, field_meta
from .planner import HitPlan, Planner, pattern_flight_time
from .vision import Camera
from .world import MAX_BALLS, Contact, World

PROJECT_ROOT = Path(__file__).resolve().parent.parent
_HIT_DEBOUNCE_S = 0.05
_TIMING_CAP = 2_000_000


@dataclass
class ArmView:
    """One arm's part of a snapshot."""

    plan: HitPlan | None
    reference: np.ndarray
    manipulability: float
    nu1: float
    nu2: float
    qp_us: float
    position_error: float


@dataclass
class VisualShape:
    """A drawable shape fixed to one of the world's bodies (static description)."""

    body: int
    """index into Snapshot.body_transforms"""
    kind: str
    """'box', 'cylinder' or 'sphere'"""
    size: tuple[float, ...]
    """box: (x, y, z); cylinder: (radius, height); sphere: (radius,)"""
    offset: np.ndarray
    """4×4 transform of the shape in its body's frame"""
    color: tuple[float, float, float]


@dataclass
class Snapshot:
    """Everything the dashboard draws, copied out of the engine at one instant."""

    t: float
    body_transforms: list[np.ndarray]
    ball_positions: np.ndarray
    ball_active: np.ndarray
    estimates: list[BallEstimate]
    arms: list[ArmView]
    hits: int
    hits_per_arm: list[int]
    drops: int
    consecutive: int
    max_consecutive: int
    qp_failures: int
    last_impact_error_mm: float | None
    warning: str
    pattern_flight_time: float
    world_version: int
    """changes whenever the world is rebuilt (its bodies and shapes may differ)"""
    shapes: list[VisualShape]
    """the drawable shapes of this world (the same list while the world is the same)"""
    extra: dict = field(default_factory=dict)


class Simulation:
    def __init__(self, params: Params, *, seed: int = 0, root: Path = PROJECT_ROOT) -> None:
        self.root = root
        self.seed = seed
        self.params = params
        self.world_version = 0
        self._build(params)
        self.reset()

    # -- construction --------------------------------------------------------------------------

    def _build(self, params: Params) -> None:
        self.world = World(params, self.root)
        rp = params.robot.racket
        offset = params.world.ball_radius_m + rp.blade_thickness_m / 2
        self.contact_offset = offset
        self.rng = np.random.default_rng(self.seed)
        self.camera = Camera(params.vision, self.rng)
        self.observer = Observer(
            params.observer,
            alpha=params.planner.alpha,
            learning_rate=params.planner.alpha_learning_rate,
            ball_radius=params.world.ball_radius_m,
            blade_radius=rp.blade_radius_m,
            blade_half_thickness=rp.blade_thickness_m / 2,
        )
        self.planner = Planner(params.planner, contact_offset=offset, ball_count=params.balls.count)
        self.controllers = [
            ArmController(params.controller, len(arm.dofs), blade_radius=rp.blade_radius_m)
            for arm in self.world.arms
        ]
        self.launcher = Launcher(params)
        self._bodies = [
            skel.getBodyNode(j)
            for skel in self.world.skeletons + self.world.balls
            for j in range(skel.getNumBodyNodes())
        ]
        self.world_version += 1
        self.shapes = self._visual_shapes()

    def reset(self) -> None:
        """Back to t = 0: arms at home, balls parked and scheduled, counters cleared."""
        self.rng = np.random.default_rng(self.seed)
        self.camera.rng = self.rng
        self.world.reset()
        self.camera.reset()
        self.observer.reset()
        self.planner.reset()
        self.launcher.reset()
        self.metrics = Metrics()
        self._last_contact = np.full(MAX_BALLS, -np.inf)
        self._infos: list[ControlInfo | None] = [None, None]
        self._refs = None
        self.warning = ""
        self._last_error_mm: float | None = None
        self._relaunch_at: dict[int, float] = {}
        self._aimed: dict[int, tuple[int, np.ndarray]] = {}
        """per ball: the racket its last throw was aimed at, and the point"""
        self.wall_time = 0.0
        for c in self.controllers:
            c.failures = 0
        self.states = [arm.read_state() for arm in self.world.arms]

    def apply(self, params: Params) -> list[str]:
        """Take a new parameter tree. Live keys act from the next tick; keys marked ``reset``
        rebuild the world, so they wait for :meth:`reset` — returned here so the caller can
        say so."""
        changed = changed_keys(self.params, params)
        needs_reset = [k for k in changed if field_meta(k).reset]
        self.params = params
        self.world.configure(params)
        self.camera.configure(params.vision)
        self.observer.configure(
            params.observer, params.planner.alpha, params.planner.alpha_learning_rate
        )
        self.planner.configure(params.planner, params.balls.count)
        for c in self.controllers:
            c.configure(params.controller)
        old_count = self.launcher.count
        self.launcher.configure(params)
        if params.balls.count != old_count:
            self.launcher.set_count(self.world, self.time)
        return needs_reset

    def rebuild(self) -> None:
        """Rebuild everything from the current parameters (after reset-only changes)."""
        self._build(self.params)
        self.reset()

    # -- running -------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return self.world.time

    def step(self) -> None:
        """One world tick: sense, estimate, plan, control, simulate, count."""
        t_start = time.perf_counter_ns()
        world = self.world
        t = world.time
        if self.camera.due(t):
            active = np.flatnonzero(world.active)
            pts = np.array([world.ball_position(i) for i in active]).reshape(-1, 3)
            self.camera.capture(t, pts)
        frames = self.camera.deliver(t)
        states = [arm.read_state() for arm in world.arms]
        self.states = states
        self.observer.record_rackets(t, states)
        for fr in frames:
            self.observer.on_frame(fr.t_capture, fr.points)
        if frames:
            self.planner.alpha = self.observer.alpha
            self.planner.update(t, self.observer.estimates(t))
        refs = self.planner.references(t)
        self._refs = refs
        for i, ctrl in enumerate(self.controllers):
            dq, info = ctrl.step(states[i], refs[i], states[1 - i])
            self._infos[i] = info
            if not info.found:
                self.metrics.qp_failures += 1
                self.warning = (
                    f"t={t:.3f} s: {world.arms[i].name} arm QP failed ({info.message}); holding"
                )
            self.metrics.qp_ns.append(int(info.qp_seconds * 1e9))
            world.command(i, dq)
        t_control = time.perf_counter_ns()
        contacts = world.step()
        self._count(contacts)
        self._drops_and_launches()
        t_end = time.perf_counter_ns()
        m = self.metrics
        m.ticks += 1
        m.tick_ns.append(t_end - t_start)
        m.control_ns.append(t_control - t_start)
        if len(m.tick_ns) > _TIMING_CAP:
            del m.tick_ns[: _TIMING_CAP // 2], m.control_ns[: _TIMING_CAP // 2]
            del m.qp_ns[:_TIMING_CAP]

    def _count(self, contacts: list[Contact]) -> None:
        t = self.world.time
        for c in contacts:
            if c.arm is None:
                continue
            fresh = t - self._last_contact[c.ball] > _HIT_DEBOUNCE_S
            self._last_contact[c.ball] = t
            if not fresh:
                continue
            pos = self.world.ball_position(c.ball).copy()
            ap = self.planner.arms[c.arm]
            plan = None
            for cand in (ap.plan, ap.last_plan):
                if cand is not None and abs(cand.t_hit - t) < 0.1:
                    plan = cand
                    break
            error = float(np.linalg.norm(pos - plan.ball_hit)) if plan is not None else None
            self._last_error_mm = error * 1000 if error is not None else None
            landing = None
            aimed = self._aimed.pop(c.ball, None)
            if aimed is not None and aimed[0] == c.arm:
                landing = float(np.hypot(*(pos[:2] - aimed[1][:2])))
            if plan is not None:
                self._aimed[c.ball] = (1 - c.arm, plan.target)
            self.metrics.hit(HitEvent(t, c.arm, c.ball, pos, error, landing))

    def _drops_and_launches(self) -> None:
        world = self.world
        t = world.time
        for i in np.flatnonzero(world.active):
            if world.out_of_play(i):
                world.park_ball(i)
                self._aimed.pop(i, None)
                self.metrics.drop(t)
                self.warning = f"t={t:.2f} s: ball {i} dropped"
                self._relaunch_at[i] = t + self.params.balls.relaunch_delay_s
        for i, t_re in list(self._relaunch_at.items()):
            if t >= t_re:
                del self._relaunch_at[i]
                if i < self.launcher.count:
                    self.launcher.schedule_free_slot(world, i, t)
        self.launcher.tick(world, t)

    def run(self, duration: float, progress=None) -> None:
        """Advance ``duration`` [s] of simulated time (``progress(fraction)`` now and then)."""
        n = round(duration / self.world.dt)
        t0 = time.perf_counter()
        every = max(n // 200, 1)
        for k in range(n):
            self.step()
            if progress is not None and k % every == 0:
                progress(k / n)
        self.wall_time += time.perf_counter() - t0
        if progress is not None:
            progress(1.0)

    # -- controls from the UI ------------------------------------------------------------------

    def launch_ball(self) -> bool:
        """Put one more parked ball into the pattern (if the count allows one)."""
        for i in range(MAX_BALLS):
            if (
                not self.world.active[i]
                and i not in self.launcher.pending
                and i not in self._relaunch_at
            ):
                if i < self.launcher.count:
                    self.launcher.schedule_free_slot(self.world, i, self.time)
                    return True
        return False

    def drop_all(self) -> None:
        """Take every ball out of play now; they come back after the relaunch delay."""
        t = self.time
        for i in range(MAX_BALLS):
            self.launcher.pending.pop(i, None)
            if self.world.active[i]:
                self.world.park_ball(i)
            if i < self.launcher.count:
                self._relaunch_at[i] = t + self.params.balls.relaunch_delay_s

    # -- reading -------------------------------------------------------------------------------

    def summary(self) -> dict:
        out = self.metrics.summary(
            balls=self.params.balls.count, sim_time=self.time, wall_time=self.wall_time
        )
        out["seed"] = self.seed
        measured = self.observer.alpha_measured
        out["launches"] = self.launcher.launches
        out["tracks"] = {
            "impacts_modelled": self.observer.impacts_modelled,
            "recoveries": self.observer.recoveries,
        }
        out["alpha"] = {
            "model": round(self.observer.alpha, 4),
            "measured": round(float(np.median(measured)), 4) if measured else None,
        }
        flights = [p.flight_time for a in self.planner.arms for p in a.history]
        out["flight_time_s"]["planned"] = round(float(np.median(flights)), 4) if flights else None
        return out

    def visual_shapes(self) -> list[VisualShape]:
        """The drawable shapes of the current world (also in every snapshot)."""
        return self.shapes

    def _visual_shapes(self) -> list[VisualShape]:
        shapes = []
        for b, body in enumerate(self._bodies):
            for sn in body.getShapeNodes():
                if not sn.hasVisualAspect():
                    continue
                shape = sn.getShape()
                kind = shape.getType()
                if kind == "BoxShape":
                    entry = ("box", tuple(shape.getSize()))
                elif kind == "CylinderShape":
                    entry = ("cylinder", (shape.getRadius(), shape.getHeight()))
                elif kind == "SphereShape":
                    entry = ("sphere", (shape.getRadius(),))
                else:
                    continue
                rgba = sn.getVisualAspect().getRGBA()
                shapes.append(
                    VisualShape(
                        b,
                        entry[0],
                        entry[1],
                        sn.getRelativeTransform().matrix().copy(),
                        (float(rgba[0]), float(rgba[1]), float(rgba[2])),
                    )
                )
        return shapes

    def snapshot(self) -> Snapshot:
        t = self.time
        arms = []
        for i, ap in enumerate(self.planner.arms):
            info = self._infos[i]
            ref = self._refs[i].p.copy() if self._refs is not None else self.states[i].p_racket
            arms.append(
                ArmView(
                    plan=ap.plan,
                    reference=ref,
                    manipulability=info.manipulability if info else 0.0,
                    nu1=info.nu1_norm if info else 0.0,
                    nu2=info.nu2_norm if info else 0.0,
                    qp_us=info.qp_seconds * 1e6 if info else 0.0,
                    position_error=info.position_error if info else 0.0,
                )
            )
        m = self.metrics
        return Snapshot(
            t=t,
            body_transforms=[b.getWorldTransform().matrix() for b in self._bodies],
            ball_positions=np.array([self.world.ball_position(i) for i in range(MAX_BALLS)]),
            ball_active=self.world.active.copy(),
            estimates=self.observer.estimates(t),
            arms=arms,
            hits=len(m.hits),
            hits_per_arm=m.hits_per_arm(),
            drops=len(m.drops),
            consecutive=m.consecutive,
            max_consecutive=m.max_consecutive,
            qp_failures=m.qp_failures,
            last_impact_error_mm=self._last_error_mm,
            warning=self.warning,
            pattern_flight_time=pattern_flight_time(self.params.planner),
            world_version=self.world_version,
            shapes=self.shapes,
        )
