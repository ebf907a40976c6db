"""The deterministic simulation loop: world → camera → observer → planner → controllers →
world, one world tick at a time.

``Simulation`` owns one of each part and only sequences them; the parts do the work (the
world its DART bookkeeping, the metrics the counting). It is not thread-safe: the background
runner (engine.runner) owns one and is the only thread that calls it.
"""

from __future__ import annotations

import time

import numpy as np

from . import flight
from .controller import ArmController, ControlInfo
from .files import FileAccess
from .launcher import Launcher
from .metrics import Metrics
from .observer import Observer
from .params import ParamError, Params, reset_keys
from .pattern import other
from .planner import HitPlan, Planner
from .snapshot import ArmView, PathView, PlanView, Snapshot, VisualShape, frozen_array
from .vision import Camera
from .world import MAX_BALLS, World

PATH_HORIZON_S = 2.5
"""a predicted path is drawn at most this far ahead [s]"""


def _plan_view(plan: HitPlan | None) -> PlanView | None:
    if plan is None:
        return None
    return PlanView(
        plan.track,
        float(plan.t_hit),
        frozen_array(plan.ball_hit),
        frozen_array(plan.v_out),
        frozen_array(plan.normal),
        float(plan.flight_time),
    )


class Simulation:
    def __init__(self, params: Params, *, seed: int = 0, access: FileAccess | None = None) -> None:
        self.access = access or FileAccess()
        self.seed = seed
        self.params = params
        self.world_version = 0
        self._build(params)
        self.reset()

    # -- construction --------------------------------------------------------------------------

    def _build(self, params: Params) -> None:
        world = World(params, self.access)
        params.check_robot([len(arm.dofs) for arm in world.arms])
        self.world = world
        rp = params.robot.racket
        offset = params.world.ball_radius_m + rp.blade_thickness_m / 2
        self.contact_offset = offset
        self.rng = np.random.default_rng(self.seed)
        self.camera = Camera(params.vision, self.rng)
        self.observer = Observer(
            params.observer,
            alpha=params.planner.alpha,
            ball_radius=params.world.ball_radius_m,
            blade_radius=rp.blade_radius_m,
            blade_half_thickness=rp.blade_thickness_m / 2,
        )
        self.planner = Planner(params.planner, contact_offset=offset, ball_count=params.balls.count)
        self.controllers = [
            ArmController(
                params.controller,
                len(arm.dofs),
                blade_radius=rp.blade_radius_m,
                dt=params.world.dt_s,
            )
            for arm in world.arms
        ]
        self.launcher = Launcher(params)
        self.world_version += 1

    def reset(self) -> None:
        """Back to t = 0: arms at home, balls parked and scheduled, counters cleared."""
        self.rng = np.random.default_rng(self.seed)
        self.camera.rng = self.rng
        self.launcher.rng = self.rng
        self.world.reset()
        self.camera.reset()
        self.observer.reset()
        self.planner.reset()
        self.launcher.reset()
        self.metrics = Metrics(self.params.metrics, dt=self.world.dt)
        self._infos: list[ControlInfo | None] = [None, None]
        self._refs = None
        self.warning = ""
        self._relaunch_at: dict[int, float] = {}
        self.wall_time = 0.0
        for c in self.controllers:
            c.reset()
        self.states = [arm.read_state() for arm in self.world.arms]

    def apply(self, params: Params) -> list[str]:
        """Take a new parameter tree. Live keys act from the next tick; keys marked ``reset``
        rebuild the world, so they wait for :meth:`rebuild` — returned here so the caller can
        say so."""
        needs_reset = reset_keys(self.params, params)
        self.params = params
        self.world.configure(params)
        self.camera.configure(params.vision)
        self.observer.configure(params.observer, params.planner.alpha)
        self.planner.configure(params.planner, params.balls.count)
        try:
            params.check_robot([len(arm.dofs) for arm in self.world.arms])
        except ParamError:
            pass  # per-joint lists for the robot a pending reset brings: they wait for it
        else:
            for c in self.controllers:
                c.configure(params.controller)
        self.metrics.configure(params.metrics)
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
        states = self.states
        self.observer.record_rackets(t, states)
        for fr in frames:
            self.observer.on_frame(fr.t_capture, fr.points)
        if frames:
            self.planner.update(t, self.observer.estimates(t), self.observer.alpha, states)
        refs = self.planner.references(t)
        self._refs = refs
        usage = self.metrics.commanded
        for i, ctrl in enumerate(self.controllers):
            s = states[i]
            dq, info = ctrl.step(s, refs[i], states[other(i)])
            self._infos[i] = info
            self.metrics.qp(info.qp_seconds, info.found, info.fallbacks)
            usage.motion(i, dq, s.dq_max, s.ddq_max, s.dddq_max)
            if not info.found:
                self.warning = (
                    f"t={t:.3f} s: {world.arms[i].name} arm QP failed ({info.message}); holding"
                )
            world.command(i, dq)
        t_control = time.perf_counter_ns()
        contacts = world.step()
        # the arms' state for the next tick, read now: nothing moves them between ticks, and
        # right after the step DART's kinematics are still in the cache (measured: the read
        # costs about half of what it does at the start of the next tick)
        self.states = [arm.read_state() for arm in world.arms]
        if world.actuation == "torque":
            measured = self.metrics.measured
            for i, arm in enumerate(world.arms):
                usage.effort(i, world.demanded_torque[i], arm.effort_max)
                dq_now = arm.skeleton.getVelocities()[arm.dofs]
                measured.motion(i, dq_now, arm.dq_max, arm.ddq_max, arm.dddq_max)
            measured.end_tick()
        usage.end_tick()
        t = world.time
        self.metrics.racket_contacts(
            t,
            ((c.ball, c.arm, c.ball_position) for c in contacts if c.arm is not None),
            self.planner,
        )
        self.metrics.plans_completed(self.planner.take_completed())
        self._drops_and_launches()
        t_end = time.perf_counter_ns()
        self.metrics.tick(t_end - t_start, t_control - t_start)

    def _drops_and_launches(self) -> None:
        world = self.world
        t = world.time
        active = world.active
        for i in range(MAX_BALLS):  # every tick: plain ints cost less than np.flatnonzero
            if active[i] and world.out_of_play(i):
                world.park_ball(i)
                self.metrics.drop(t, i)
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
                self.metrics.drop(t, i)  # a drop like any other: counted, the run ends
            if i < self.launcher.count:
                self._relaunch_at[i] = t + self.params.balls.relaunch_delay_s

    # -- reading -------------------------------------------------------------------------------

    def summary(self) -> dict:
        out = self.metrics.summary(
            balls=self.params.balls.count, sim_time=self.time, wall_time=self.wall_time
        )
        out["seed"] = self.seed
        out["robot_warnings"] = list(self.world.warnings)
        measured = self.observer.alpha_measured.median()
        out["launches"] = self.launcher.launches
        out["tracks"] = {
            "impacts_modelled": self.observer.impacts_modelled,
            "recoveries": self.observer.recoveries,
        }
        out["alpha"] = {
            "model": round(self.observer.alpha, 4),
            "measured": round(measured, 4) if measured is not None else None,
        }
        return out

    @property
    def shapes(self) -> tuple[VisualShape, ...]:
        """The drawable shapes of the current world (also in every snapshot)."""
        return self.world.shapes

    def _paths(self, t: float) -> tuple[PathView, ...]:
        plans = {a.plan.track: a.plan for a in self.planner.arms if a.plan is not None}
        pattern = self.planner.pattern
        z_hit = float(np.mean(np.concatenate([pts[:, 2] for pts in pattern.points])))
        out = []
        for est in self.observer.estimates(t):
            plan = plans.get(est.track)
            if plan is not None and plan.t_hit > est.t:
                duration = float(plan.t_hit - est.t)
            else:
                duration = flight.descent_time(est.p, est.v, z_hit) or 0.0
            duration = min(duration, PATH_HORIZON_S)
            if duration > 1e-3:
                out.append(PathView(est.track, frozen_array(est.p), frozen_array(est.v), duration))
        return tuple(out)

    def snapshot(self) -> Snapshot:
        """A frozen copy of what the dashboard draws (call it from the engine's thread)."""
        t = self.time
        arms = []
        for i, ap in enumerate(self.planner.arms):
            info = self._infos[i]
            ref = self._refs[i].p if self._refs is not None else self.states[i].p_racket
            n_ref = self._refs[i].n if self._refs is not None else self.states[i].normal
            n_now = self.states[i].normal
            arms.append(
                ArmView(
                    plan=_plan_view(ap.plan),
                    reference=frozen_array(ref),
                    manipulability=info.manipulability if info else 0.0,
                    nu1=info.nu1_norm if info else 0.0,
                    nu2=info.nu2_norm if info else 0.0,
                    qp_us=info.qp_seconds * 1e6 if info else 0.0,
                    position_error=info.position_error if info else 0.0,
                    limit_ratios=dict(self.metrics.commanded.latest.get(i, {})),
                    normal_error=float(
                        np.arctan2(np.linalg.norm(np.cross(n_now, n_ref)), np.dot(n_now, n_ref))
                    ),
                )
            )
        m = self.metrics
        world = self.world
        return Snapshot(
            t=t,
            body_transforms=world.body_transforms(),
            ball_positions=frozen_array([world.ball_position(i) for i in range(MAX_BALLS)]),
            ball_active=np.array(world.active, dtype=bool),
            paths=self._paths(t),
            arms=tuple(arms),
            hits=m.hits,
            hits_per_arm=tuple(m.hits_per_arm),
            drops=m.drops,
            consecutive=m.consecutive,
            max_consecutive=m.max_consecutive,
            qp_failures=m.qp_failures,
            limit_overs={k: v for k, v in m.commanded.over.items() if m.commanded.seen[k]},
            limit_fallbacks=m.limit_fallbacks,
            ticks=m.ticks,
            last_impact_error_mm=m.last_impact_error_mm,
            warning=self.warning,
            pattern_flight_time=self.planner.pattern.flight_time,
            world_version=self.world_version,
            shapes=world.shapes,
            robot_warnings=tuple(world.warnings),
            last_landing_error_mm=(
                m.recent_hits[-1].landing * 1000
                if m.recent_hits and m.recent_hits[-1].landing is not None
                else None
            ),
            balls_waiting=sum(
                i < self.launcher.count for i in set(self.launcher.pending) | set(self._relaunch_at)
            ),
        )
