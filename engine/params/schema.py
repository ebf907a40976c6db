"""The parameter tree: every tunable of the engine, once, with its unit, its range and a line
of documentation. Presets (JSON), the dashboard's controls, the CLI's ``--set dotted.key=value``
and validation are all derived from these dataclasses; nothing else defines a tunable.

Fields marked ``advanced`` are rarely changed (thresholds of the observer's bookkeeping, the
planner's search grid, ...): they are tunables all the same, and the dashboard folds them
away. Each section checks the rules across its own fields in ``check``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..bounds import MAX_HELD_JOINTS, MAX_IMPACT_POINTS, MAX_JOINTS, MAX_PACKAGE_DIRS
from .tree import ParamError, param, section

Vec3 = tuple[float, float, float]


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(c * c for c in v))


@dataclass(frozen=True)
class ImpactPoint:
    """A nominal impact point b_j^i of racket i and its nominal direction n_j^i."""

    position: Vec3 = param(
        (0.55, 0.25, 0.45),
        "ball centre at impact, world frame",
        unit="m",
        lo=-2.0,
        hi=2.0,
        step=0.005,
    )
    normal: Vec3 = param(
        (0.0, 0.0, 1.0),
        "nominal racket normal at this point; the planned normal stays within "
        "planner.max_tilt_deg of it",
        lo=-1.0,
        hi=1.0,
        step=0.01,
    )

    def check(self, key: str) -> None:
        if _norm(self.normal) < 1e-6:
            raise ParamError(f"{key}.normal", "must not be the zero vector")


PANDA_VELOCITY = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
PANDA_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
PANDA_JERK = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
PANDA_EFFORT = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


@dataclass(frozen=True)
class ArmLimits:
    """What the real arm can do (Franka Emika Panda's published limits by default). The
    controller keeps its commands inside them; the metrics report how close it came."""

    velocity: tuple[float, ...] = param(
        PANDA_VELOCITY,
        "joint velocity limits, one per joint; empty: the URDF's",
        unit="rad/s",
        lo=0.01,
        hi=50.0,
        reset=True,
        max_length=MAX_JOINTS,
    )
    acceleration: tuple[float, ...] = param(
        PANDA_ACCELERATION,
        "joint acceleration limits, one per joint",
        unit="rad/s²",
        lo=0.1,
        hi=1000.0,
        reset=True,
        max_length=MAX_JOINTS,
    )
    jerk: tuple[float, ...] = param(
        PANDA_JERK,
        "joint jerk limits, one per joint",
        unit="rad/s³",
        lo=1.0,
        hi=1e6,
        reset=True,
        max_length=MAX_JOINTS,
    )
    effort: tuple[float, ...] = param(
        PANDA_EFFORT,
        "joint torque limits, one per joint; empty: the URDF's",
        unit="N·m",
        lo=0.01,
        hi=10000.0,
        reset=True,
        max_length=MAX_JOINTS,
    )
    racket_speed: float = param(
        1.7, "largest speed of the blade centre", unit="m/s", lo=0.1, hi=10.0, reset=True
    )
    racket_acceleration: float = param(
        13.0,
        "largest acceleration of the blade centre",
        unit="m/s²",
        lo=0.1,
        hi=100.0,
        reset=True,
    )


@dataclass(frozen=True)
class ArmParams:
    """One arm: where its URDF is, which chain of it is the arm, and where the racket sits."""

    urdf: str = param(
        "static/dual_panda.urdf",
        "URDF file (relative to the project root, or absolute); arms naming the same file "
        "and the same mount share one loaded skeleton",
        reset=True,
    )
    base_link: str = param("left_link0", "first link of the arm's chain", reset=True)
    tip_link: str = param("left_flange", "link the racket is fixed to", reset=True)
    mount_xyz: Vec3 = param(
        (0.0, 0.0, 0.0),
        "position of the URDF's root link in the world",
        unit="m",
        lo=-3.0,
        hi=3.0,
        reset=True,
    )
    mount_rpy: Vec3 = param(
        (0.0, 0.0, 0.0),
        "roll-pitch-yaw of the URDF's root link in the world",
        unit="rad",
        lo=-math.pi,
        hi=math.pi,
        reset=True,
    )
    racket_xyz: Vec3 = param(
        (0.0, 0.0, 0.175),
        "blade centre in the tip link's frame",
        unit="m",
        lo=-1.0,
        hi=1.0,
        reset=True,
    )
    racket_rpy: Vec3 = param(
        (-math.pi / 2, 0.0, 0.0),
        "racket frame in the tip link's frame (its z axis is the blade normal, its +y axis "
        "points along the handle)",
        unit="rad",
        lo=-math.pi,
        hi=math.pi,
        reset=True,
    )
    home: tuple[float, ...] = param(
        (0.0, 0.0, 0.0, -1.8, 0.0, 1.3, 0.5),
        "home configuration of the arm's joints (one value per joint of the chain)",
        unit="rad",
        lo=-6.3,
        hi=6.3,
        reset=True,
        max_length=MAX_JOINTS,
    )
    limits: ArmLimits = section(
        ArmLimits, "the arm's velocity, acceleration, jerk and torque limits"
    )


def _left_arm() -> ArmParams:
    return ArmParams(
        base_link="left_link0",
        tip_link="left_flange",
        racket_rpy=(-math.pi / 2, 0.0, 0.0),
        home=(0.3731, 0.1797, 0.0175, -1.8127, -1.1388, 1.3171, 0.5284),
    )


def _right_arm() -> ArmParams:
    return ArmParams(
        base_link="right_link0",
        tip_link="right_flange",
        racket_rpy=(math.pi / 2, 0.0, 0.0),
        home=(-0.3731, 0.1797, -0.0175, -1.8127, 1.1388, 1.3171, -0.5284),
    )


@dataclass(frozen=True)
class RacketParams:
    blade_radius_m: float = param(0.075, "blade radius", unit="m", lo=0.03, hi=0.15, reset=True)
    blade_thickness_m: float = param(
        0.006, "blade thickness", unit="m", lo=0.002, hi=0.03, reset=True
    )
    handle_length_m: float = param(
        0.10, "handle length (drawn and collided)", unit="m", lo=0.0, hi=0.3, reset=True
    )
    handle_radius_m: float = param(
        0.013, "handle radius", unit="m", lo=0.005, hi=0.05, reset=True, advanced=True
    )
    mass_kg: float = param(0.17, "racket mass", unit="kg", lo=0.01, hi=2.0, reset=True)


@dataclass(frozen=True)
class HeldJoint:
    """A joint outside both arms' chains, held at a set position (a finger, a torso lift)."""

    name: str = param("", "joint name in the URDF", reset=True)
    value: float = param(
        0.0,
        "position it is held at (clipped into the joint's limits)",
        unit="rad or m",
        lo=-10.0,
        hi=10.0,
        reset=True,
    )


@dataclass(frozen=True)
class RobotParams:
    left: ArmParams = param(_left_arm(), "left arm (y > 0)")
    right: ArmParams = param(_right_arm(), "right arm (y < 0)")
    racket: RacketParams = section(RacketParams, "the racket fixed at each tip")
    default_velocity_limit: float = param(
        2.0,
        "joint velocity limit used where the URDF gives none",
        unit="rad/s",
        lo=0.1,
        hi=10.0,
        reset=True,
        advanced=True,
    )
    package_dirs: tuple[str, ...] = param(
        (),
        "directories searched first for package://NAME/... URIs (a package itself, or a "
        "folder holding packages; relative to the project, or absolute); files are still read "
        "only from the allowed directories",
        reset=True,
        max_length=MAX_PACKAGE_DIRS,
    )
    hold: tuple[HeldJoint, ...] = param(
        (),
        "joints outside the arms' chains and their held positions; any other such joint is "
        "held at 0 (clipped into its limits)",
        max_length=MAX_HELD_JOINTS,
        min_length=0,
    )

    def check(self, key: str) -> None:
        names = [h.name for h in self.hold]
        for i, name in enumerate(names):
            if not name:
                raise ParamError(f"{key}.hold.{i}.name", "needs a joint name")
            if name in names[:i]:
                raise ParamError(f"{key}.hold.{i}.name", f"{name!r} is listed twice")


@dataclass(frozen=True)
class WorldParams:
    """The truth: what DART simulates. The controller does not read these."""

    dt_s: float = param(0.001, "world time step", unit="s", lo=0.0002, hi=0.005, reset=True)
    alpha: float = param(
        0.85,
        "α_world: restitution of ball–racket contacts (DART multiplies the two bodies' "
        "coefficients; the racket's is 1)",
        lo=0.0,
        hi=1.0,
        step=0.01,
    )
    ball_mass_kg: float = param(0.0027, "ball mass", unit="kg", lo=0.0005, hi=0.1, reset=True)
    ball_radius_m: float = param(0.02, "ball radius", unit="m", lo=0.005, hi=0.06, reset=True)
    drag_coefficient: float = param(
        0.0,
        "quadratic air drag coefficient C_d on the balls (0 = off)",
        lo=0.0,
        hi=1.0,
        step=0.01,
    )
    air_density: float = param(1.2, "air density", unit="kg/m³", lo=0.0, hi=2.0)
    friction: float = param(
        0.0, "Coulomb friction of the balls' contacts", lo=0.0, hi=1.0, step=0.01
    )
    collision_detector: str = param(
        "fcl", "DART collision detector", choices=("fcl", "bullet", "dart", "ode"), reset=True
    )
    actuation: str = param(
        "velocity",
        "how the arms follow the joint velocity commands: 'velocity' (DART's velocity actuators "
        "follow exactly) or 'torque' (a joint torque loop: computed torque from DART's mass "
        "matrix, Coriolis and gravity terms plus velocity and position gains, clipped to the "
        "effort limits)",
        choices=("velocity", "torque"),
        reset=True,
    )
    velocity_gain: float = param(
        200.0,
        "velocity gain K_v of the torque loop (world.actuation = 'torque')",
        unit="1/s",
        lo=1.0,
        hi=2000.0,
    )
    position_gain: float = param(
        10000.0,
        "position gain K_p of the torque loop, on the integrated velocity commands "
        "(K_v²/4: critically damped)",
        unit="1/s²",
        lo=0.0,
        hi=1e6,
    )
    drop_height_m: float = param(
        0.1,
        "a ball whose centre falls below this height is a drop",
        unit="m",
        lo=-1.0,
        hi=1.5,
    )
    workspace_min: Vec3 = param(
        (-0.5, -1.2, -1.0),
        "a ball leaving this box is a drop (lower corner)",
        unit="m",
        lo=-5.0,
        hi=5.0,
    )
    workspace_max: Vec3 = param(
        (1.6, 1.2, 4.0),
        "a ball leaving this box is a drop (upper corner)",
        unit="m",
        lo=-5.0,
        hi=5.0,
    )

    def check(self, key: str) -> None:
        for i, (lo, hi) in enumerate(zip(self.workspace_min, self.workspace_max, strict=True)):
            if lo >= hi:
                raise ParamError(
                    f"{key}.workspace_max.{i}", f"must exceed workspace_min.{i} ({lo})"
                )


@dataclass(frozen=True)
class BallParams:
    """The balls in play and the launcher that feeds them (part of the world)."""

    count: int = param(1, "number of balls in play", lo=0, hi=5, step=1)
    launch_height_m: float = param(
        0.45,
        "a ball is introduced this far above the racket's waiting point; about the pattern's "
        "apex rise g·F²/8 gives its first hit the pattern's racket speed",
        unit="m",
        lo=0.05,
        hi=4.0,
    )
    launch_spread_m: float = param(
        0.0,
        "largest horizontal offset of a ball's release point from straight above the racket's "
        "waiting point: each launch draws a point uniformly in the disc of this radius, from "
        "the simulation's seeded random numbers (0: no offset, nothing drawn)",
        unit="m",
        lo=0.0,
        hi=0.1,
        step=0.001,
    )
    first_arrival_s: float = param(
        0.6, "time of the first ball's first impact after a reset", unit="s", lo=0.35, hi=5.0
    )
    relaunch_delay_s: float = param(
        0.5,
        "after a drop, wait this long before re-introducing the ball",
        unit="s",
        lo=0.0,
        hi=10.0,
    )
    slot_grid_s: float = param(
        0.005,
        "time grid on which the launcher searches a free slot of the pattern",
        unit="s",
        lo=0.001,
        hi=0.05,
        advanced=True,
    )
    release_margin_s: float = param(
        0.05,
        "earliest release after a launch is asked for, on top of the fall time",
        unit="s",
        lo=0.0,
        hi=1.0,
        advanced=True,
    )
    side_band_m: float = param(
        0.2,
        "a ball in play counts as heading for a racket when it comes down within this distance "
        "(across the rackets) of that racket's row of nominal points",
        unit="m",
        lo=0.01,
        hi=1.0,
        advanced=True,
    )
    min_spacing: float = param(
        0.6,
        "a slot needs at least this fraction of the pattern's even spacing 2F/N to the "
        "other balls' arrivals at its racket",
        lo=0.0,
        hi=1.0,
        advanced=True,
    )


@dataclass(frozen=True)
class VisionParams:
    """The simulated camera: noisy, late, unlabelled detections of ball centres."""

    rate_hz: float = param(200.0, "detection rate", unit="Hz", lo=10.0, hi=1000.0, step=10.0)
    noise_m: float = param(
        0.002,
        "standard deviation of the detection noise per axis",
        unit="m",
        lo=0.0,
        hi=0.02,
        step=0.0005,
    )
    latency_s: float = param(
        0.010, "delay between capture and delivery", unit="s", lo=0.0, hi=0.1, step=0.001
    )
    dropout: float = param(
        0.0, "probability that a ball is missed in a frame", lo=0.0, hi=0.9, step=0.01
    )


@dataclass(frozen=True)
class ObserverParams:
    """One Kalman filter per ball on eq. (1)."""

    accel_noise: float = param(
        0.1,
        "white acceleration noise of the filter's model",
        unit="m/s²",
        lo=0.0,
        hi=50.0,
    )
    measurement_noise_m: float = param(
        0.002,
        "detection noise the filter assumes (per axis)",
        unit="m",
        lo=0.0001,
        hi=0.05,
        step=0.0005,
    )
    gate: float = param(
        8.0,
        "association gate: Mahalanobis distance a detection may lie from a track",
        lo=1.0,
        hi=30.0,
    )
    impact: str = param(
        "model",
        "through an impact: 'model' applies eq. (3) with the racket's measured motion, "
        "'reinit' restarts the track from the next detections",
        choices=("model", "reinit"),
    )
    impact_position_std_m: float = param(
        0.003, "position uncertainty added at a modelled impact", unit="m", lo=0.0, hi=0.1
    )
    impact_velocity_std: float = param(
        0.15, "velocity uncertainty added at a modelled impact", unit="m/s", lo=0.0, hi=5.0
    )
    init_velocity_std: float = param(
        3.0, "velocity uncertainty of a new track", unit="m/s", lo=0.1, hi=20.0
    )
    recover_distance_m: float = param(
        0.08,
        "a detection outside the gate but this close to a track that got none restarts that "
        "track's velocity instead of starting a new track",
        unit="m",
        lo=0.0,
        hi=0.5,
    )
    confirm_detections: int = param(
        3, "detections before a new track is used for planning", lo=1, hi=20, step=1
    )
    timeout_s: float = param(
        0.08, "a track without detections for this long is dropped", unit="s", lo=0.01, hi=1.0
    )
    alpha_learning_rate: float = param(
        0.0,
        "0: the model's α stays as set (planner.alpha); > 0: it follows the α measured at "
        "each impact (weight of one measurement)",
        lo=0.0,
        hi=1.0,
        step=0.05,
    )
    alpha_settle_s: float = param(
        0.08,
        "α of an impact is measured from the filter's velocity this long after it",
        unit="s",
        lo=0.01,
        hi=0.5,
        advanced=True,
    )
    alpha_min_updates: int = param(
        8,
        "detections needed after an impact before its α is measured",
        lo=1,
        hi=100,
        step=1,
        advanced=True,
    )
    alpha_plausible_min: float = param(
        0.1, "a measured α below this is discarded", lo=0.0, hi=1.0, advanced=True
    )
    alpha_plausible_max: float = param(
        1.3, "a measured α above this is discarded", lo=0.5, hi=3.0, advanced=True
    )
    graze_speed: float = param(
        1.0,
        "an impact whose normal approach speed is below this is a graze: its α is not measured",
        unit="m/s",
        lo=0.0,
        hi=10.0,
        advanced=True,
    )
    merge_distance_m: float = param(
        0.015,
        "two tracks closer than this (and merge_speed) describe one ball and are merged",
        unit="m",
        lo=0.0,
        hi=0.2,
        advanced=True,
    )
    merge_speed: float = param(
        0.5,
        "two tracks whose velocities differ by less than this (and merge_distance_m) are merged",
        unit="m/s",
        lo=0.0,
        hi=5.0,
        advanced=True,
    )
    racket_speed_bound: float = param(
        4.0,
        "fastest a racket is assumed to move when the observer decides whether a ball can "
        "meet it within a frame",
        unit="m/s",
        lo=0.5,
        hi=20.0,
        advanced=True,
    )

    def check(self, key: str) -> None:
        if self.alpha_plausible_min >= self.alpha_plausible_max:
            raise ParamError(
                f"{key}.alpha_plausible_max",
                f"must exceed alpha_plausible_min ({self.alpha_plausible_min})",
            )


@dataclass(frozen=True)
class PlannerParams:
    alpha: float = param(
        0.85,
        "α of the impact model, eq. (3) (separate from world.alpha)",
        lo=0.0,
        hi=1.0,
        step=0.01,
    )
    normal_law: str = param(
        "exact",
        "racket normal: 'exact' from eq. (3) (n_r ∝ v_out − v_in) or the report's heuristic 'eq4'",
        choices=("exact", "eq4"),
    )
    throw: str = param(
        "flight_time", "what fixes a throw's parabola", choices=("flight_time", "apex")
    )
    flight_time_s: float = param(
        0.6,
        "flight time of a throw from racket to racket",
        unit="s",
        lo=0.25,
        hi=2.0,
        step=0.01,
    )
    apex_height_m: float = param(
        0.45,
        "apex height of a throw above the higher impact point (throw = 'apex')",
        unit="m",
        lo=0.05,
        hi=3.0,
        step=0.01,
    )
    flight_time_adjust_s: float = param(
        0.04,
        "how much a throw's flight time may change to keep hits at one racket apart (each "
        "0.1 s costs the racket about 0.27 m/s more at the hit, a harder turn-round after it)",
        unit="s",
        lo=0.0,
        hi=0.5,
    )
    swing_time_s: float = param(
        0.06,
        "the swing around an impact: half of it before and half after it the racket moves "
        "along the normal at the impact's speed (the spacing of hits allows for it)",
        unit="s",
        lo=0.02,
        hi=0.5,
    )
    commit_time_s: float = param(
        0.15,
        "from this long before its impact a racket is bound to its ball: no other ball is "
        "considered and the plan only follows it",
        unit="s",
        lo=0.01,
        hi=1.0,
    )
    racket_speed_max: float = param(
        1.5,
        "peak racket speed the planner allows for when it spaces the balls' arrivals",
        unit="m/s",
        lo=0.1,
        hi=10.0,
    )
    racket_speed_limit: float = param(
        1.7,
        "peak racket speed a move between two hits may need; a ball that would need more "
        "is not taken (at most the arms' racket speed limit)",
        unit="m/s",
        lo=0.1,
        hi=10.0,
    )
    racket_acceleration_max: float = param(
        4.0,
        "peak racket acceleration the planner allows for when it spaces the balls' arrivals",
        unit="m/s²",
        lo=0.1,
        hi=100.0,
    )
    racket_acceleration_limit: float = param(
        12.0,
        "peak racket acceleration a move between two hits may need; a ball that would need "
        "more is not taken (at most the arms' racket acceleration limit; the joints' own "
        "limits are checked through the Jacobian besides)",
        unit="m/s²",
        lo=0.1,
        hi=100.0,
    )
    max_tilt_deg: float = param(
        30.0,
        "largest angle between a planned racket normal and the nominal direction",
        unit="deg",
        lo=0.0,
        hi=80.0,
    )
    reach_m: float = param(
        0.25,
        "an intercept farther than this from every nominal point of a racket is not its to take",
        unit="m",
        lo=0.02,
        hi=1.0,
    )
    rest_time_s: float = param(
        0.5,
        "time a racket with no ball to play takes back to its rest pose",
        unit="s",
        lo=0.05,
        hi=5.0,
        advanced=True,
    )
    replan_tolerance_s: float = param(
        0.05,
        "once a swing has started, its plan follows the ball only while the predicted impact "
        "time stays this close to the planned one",
        unit="s",
        lo=0.0,
        hi=0.5,
        advanced=True,
    )
    ball_clearance_m: float = param(
        0.07,
        "a throw keeps the ball at least this far (centre to centre) from every other ball's "
        "predicted path, if a flight time within flight_time_adjust_s allows it",
        unit="m",
        lo=0.0,
        hi=0.5,
    )
    arm_hysteresis_m: float = param(
        0.05,
        "a ball stays with the racket it was given to while it comes down no more than this "
        "farther from that racket's nominal points than from the other's",
        unit="m",
        lo=0.0,
        hi=0.5,
        advanced=True,
    )
    keep_margin: float = param(
        1.25,
        "the ball a racket is already after stays its own while reaching it needs no more "
        "than this times racket_speed_limit and racket_acceleration_limit",
        lo=1.0,
        hi=3.0,
        advanced=True,
    )
    freeze_time_s: float = param(
        0.06,
        "a plan is no longer changed this close to its impact",
        unit="s",
        lo=0.0,
        hi=0.3,
        advanced=True,
    )
    min_lead_s: float = param(
        0.03,
        "a hit due sooner than this is not taken",
        unit="s",
        lo=0.0,
        hi=0.5,
        advanced=True,
    )
    timing_margin_s: float = param(
        0.02,
        "spare time asked for on top of a racket's move time when spacing arrivals",
        unit="s",
        lo=0.0,
        hi=0.5,
        advanced=True,
    )
    flight_time_grid_s: float = param(
        0.005,
        "grid of flight times searched within flight_time_adjust_s",
        unit="s",
        lo=0.001,
        hi=0.05,
        advanced=True,
    )
    min_flight_time_s: float = param(
        0.2,
        "shortest flight time a throw may be given",
        unit="s",
        lo=0.05,
        hi=2.0,
        advanced=True,
    )
    left: tuple[ImpactPoint, ...] = param(
        (
            ImpactPoint((0.45, 0.25, 0.45), (0.0, -0.27, 0.963)),
            ImpactPoint((0.55, 0.25, 0.45), (0.0, -0.27, 0.963)),
            ImpactPoint((0.65, 0.25, 0.45), (0.0, -0.27, 0.963)),
        ),
        "nominal impact points of the left racket",
        max_length=MAX_IMPACT_POINTS,
    )
    right: tuple[ImpactPoint, ...] = param(
        (
            ImpactPoint((0.45, -0.25, 0.45), (0.0, 0.27, 0.963)),
            ImpactPoint((0.55, -0.25, 0.45), (0.0, 0.27, 0.963)),
            ImpactPoint((0.65, -0.25, 0.45), (0.0, 0.27, 0.963)),
        ),
        "nominal impact points of the right racket",
        max_length=MAX_IMPACT_POINTS,
    )


@dataclass(frozen=True)
class ControllerParams:
    """The QP of the report's §III-B, one per arm."""

    solver: str = param(
        "daqp",
        "QP solver (daqp and osqp through their own APIs, the others through qpsolvers)",
        choices=("daqp", "osqp", "quadprog", "proxqp"),
    )
    k1: float = param(
        40.0, "k₁: convergence rate of the racket position task", unit="1/s", lo=0.0, hi=200.0
    )
    k1_orientation: float = param(
        30.0, "k₁ of the racket orientation task", unit="1/s", lo=0.0, hi=200.0
    )
    k2: float = param(
        20.0, "k₂: convergence rate of the inequality tasks", unit="1/s", lo=0.0, hi=200.0
    )
    w1: float = param(1000.0, "w₁: weight of the equality slacks ν₁", lo=0.001, hi=1e6)
    w2: float = param(1e5, "w₂: weight of the inequality slacks ν₂", lo=0.001, hi=1e8)
    manipulability_weight: float = param(
        0.01, "weight of the manipulability term ∂η₃/∂θᵀθ̇", lo=0.0, hi=10.0, step=0.001
    )
    joint_weights: tuple[float, ...] = param(
        (0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01),
        "diagonal of Q, one weight per joint of an arm",
        lo=1e-6,
        hi=10.0,
        max_length=MAX_JOINTS,
    )
    joint_margin_rad: float = param(
        0.1,
        "b₂ of the joint limits: distance kept from each position limit",
        unit="rad",
        lo=0.0,
        hi=1.0,
    )
    separation_m: float = param(
        0.12,
        "b₂ of the separation limit: smallest gap between the two rackets' blades and wrists",
        unit="m",
        lo=0.0,
        hi=1.0,
    )
    wrist_radius_m: float = param(
        0.06,
        "radius of the sphere around each wrist that the separation limit keeps apart",
        unit="m",
        lo=0.0,
        hi=0.3,
        advanced=True,
    )
    racket_z_min_m: float = param(
        0.2,
        "b₂ of the blade-height limit: lowest height of a blade centre",
        unit="m",
        lo=-1.0,
        hi=2.0,
    )
    velocity_scale: float = param(
        1.0,
        "joint velocity bounds as a fraction of the arm's limits",
        lo=0.05,
        hi=1.0,
        step=0.05,
    )
    limits: str = param(
        "robot",
        "hard bounds on each tick's joint velocities: 'robot' keeps velocity, acceleration and "
        "jerk within the arm's limits and brakes in time for them and the position limits; "
        "'velocity' bounds the velocity only (the arm may accelerate without limit)",
        choices=("robot", "velocity"),
    )
    braking: float = param(
        0.5,
        "fraction of a joint's acceleration limit the position-limit braking may plan with",
        lo=0.05,
        hi=1.0,
        advanced=True,
    )
    correction_acceleration: float = param(
        3.0,
        "under the arm's limits, a racket position error is closed no faster than a racket "
        "with this acceleration can stop at it (k₁ near the target)",
        unit="m/s²",
        lo=0.1,
        hi=100.0,
        advanced=True,
    )
    correction_angular_acceleration: float = param(
        20.0,
        "the same for the racket normal's error",
        unit="rad/s²",
        lo=0.1,
        hi=1000.0,
        advanced=True,
    )
    cartesian_braking: float = param(
        2.0,
        "deceleration the separation and blade-height limits allow for when they cap the "
        "approach to their bound (controller.limits = 'robot')",
        unit="m/s²",
        lo=0.1,
        hi=50.0,
        advanced=True,
    )

    def check(self, key: str) -> None:
        if len(self.joint_weights) == 0:
            raise ParamError(f"{key}.joint_weights", "needs one weight per joint")


@dataclass(frozen=True)
class MetricsParams:
    """How hits are counted and matched to their plans."""

    hit_debounce_s: float = param(
        0.05,
        "contacts of one ball closer together than this count as one hit",
        unit="s",
        lo=0.0,
        hi=0.5,
        advanced=True,
    )
    plan_match_window_s: float = param(
        0.1,
        "a hit is compared with the racket's plan whose impact time is this close to it",
        unit="s",
        lo=0.0,
        hi=1.0,
        advanced=True,
    )


MAX_OBJECTIVES = 8
"""most objective values a preset's meta section records"""


@dataclass(frozen=True)
class PresetMeta:
    """Where a preset came from: filled in by ``juggle tune --save-best`` (and the dashboard's
    Studies tab) with the study and trial that found it; empty in a hand-made preset. The
    engine does not read it."""

    study: str = param("", "the Optuna study that found this tuning ('' if none)")
    trial: int = param(-1, "that study's trial number (-1 if none)", lo=-1, hi=10**9)
    objectives: tuple[float, ...] = param(
        (),
        "the trial's objective values, in the order of objective_names",
        max_length=MAX_OBJECTIVES,
    )
    objective_names: tuple[str, ...] = param(
        (), "what each objective value measures (juggle tune --objective)", max_length=8
    )
    date: str = param("", "when the preset was written (ISO 8601, UTC)")
    conditions: str = param(
        "",
        "evaluation conditions this preset defines for juggle eval and tune, in the syntax of "
        "--condition (NAME:key=lo:hi,key=value), several separated by ';'",
    )

    def check(self, key: str) -> None:
        if len(self.objectives) != len(self.objective_names) and self.objective_names:
            raise ParamError(
                f"{key}.objective_names",
                f"names {len(self.objective_names)} objectives but objectives has "
                f"{len(self.objectives)} values",
            )


@dataclass(frozen=True)
class Params:
    """The whole tunable state of a simulation."""

    description: str = param(
        "",
        "one line saying what this preset is for (shown by `juggle presets list` and the "
        "dashboard's preset list); changes nothing in the simulation",
    )
    robot: RobotParams = section(RobotParams, "robot description")
    world: WorldParams = section(WorldParams, "simulated world (truth)")
    balls: BallParams = section(BallParams, "balls and launcher")
    vision: VisionParams = section(VisionParams, "simulated camera")
    observer: ObserverParams = section(ObserverParams, "ball observer")
    planner: PlannerParams = section(PlannerParams, "impact planner")
    controller: ControllerParams = section(ControllerParams, "per-arm QP controller")
    metrics: MetricsParams = section(MetricsParams, "counting hits")
    meta: PresetMeta = section(PresetMeta, "where the preset came from (a tuning study)")

    def check(self, key: str) -> None:
        pp = self.planner
        for side in ("left", "right"):
            lim = getattr(self.robot, side).limits
            if pp.racket_speed_limit > lim.racket_speed:
                raise ParamError(
                    "planner.racket_speed_limit",
                    f"{pp.racket_speed_limit} m/s is above the {side} racket's limit "
                    f"robot.{side}.limits.racket_speed ({lim.racket_speed} m/s)",
                )
            if pp.racket_acceleration_limit > lim.racket_acceleration:
                raise ParamError(
                    "planner.racket_acceleration_limit",
                    f"{pp.racket_acceleration_limit} m/s² is above the {side} racket's limit "
                    f"robot.{side}.limits.racket_acceleration ({lim.racket_acceleration} m/s²)",
                )

    def check_robot(self, joints: Sequence[int]) -> None:
        """Refuse a tree whose per-joint lists do not fit arms with ``joints`` joints each."""
        n = len(self.controller.joint_weights)
        for side, count in zip(("left", "right"), joints, strict=False):
            if n != count:
                raise ParamError(
                    "controller.joint_weights",
                    f"has {n} weights but the {side} arm has {count} joints",
                )
            limits = getattr(self.robot, side).limits
            for name in ("velocity", "acceleration", "jerk", "effort"):
                values = getattr(limits, name)
                optional = name in ("velocity", "effort")
                if len(values) != count and not (optional and not values):
                    raise ParamError(
                        f"robot.{side}.limits.{name}",
                        f"has {len(values)} values but the {side} arm has {count} joints",
                    )


RENAMED = {"planner.alpha_learning_rate": "observer.alpha_learning_rate"}
"""keys of older presets and where they live now"""


def migrate(data: dict) -> dict:
    """Move the keys of an older preset to their current places (in a copy)."""
    if not isinstance(data, dict):
        return data
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for old, new in RENAMED.items():
        (s_old, k_old), (s_new, k_new) = old.split("."), new.split(".")
        sec = data.get(s_old)
        if isinstance(sec, dict) and k_old in sec:
            target = data.setdefault(s_new, {})
            if isinstance(target, dict):
                target.setdefault(k_new, sec.pop(k_old))
    return data
