"""The one typed parameter tree.

Every tunable of the engine lives here, once, with its unit, its range and a line of
documentation. Presets (JSON), the dashboard's sliders, the CLI's ``--set dotted.key=value`` and
validation are all derived from these dataclasses; nothing else defines a tunable.

Trees are frozen: a change produces a new, validated tree (:func:`with_value`), which the
runner swaps in at a tick boundary.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

Vec3 = tuple[float, float, float]


class ParamError(ValueError):
    """A parameter value or preset is invalid. ``key`` is the dotted path of the bad entry."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key or '<root>'}: {message}")
        self.key = key
        self.message = message


@dataclass(frozen=True)
class Meta:
    """What the tree knows about one field besides its type and default."""

    doc: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    step: float | None = None
    choices: tuple[str, ...] | None = None
    reset: bool = False
    """The change takes effect at the next reset (it rebuilds the world)."""
    length: int | None = None
    """Fixed length of a list of numbers."""


def param(
    default: Any,
    doc: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    step: float | None = None,
    choices: tuple[str, ...] | None = None,
    reset: bool = False,
    length: int | None = None,
) -> Any:
    meta = Meta(doc, unit, lo, hi, step, choices, reset, length)
    if isinstance(default, (list, tuple)) and not isinstance(default, str):
        value = tuple(default)
        return field(default=value, metadata={"meta": meta})
    if dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata={"meta": meta})
    return field(default=default, metadata={"meta": meta})


def section(cls: type, doc: str) -> Any:
    return field(default_factory=cls, metadata={"meta": Meta(doc)})


# ----------------------------------------------------------------------------------------------
# The tree
# ----------------------------------------------------------------------------------------------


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
        "home configuration of the arm's joints",
        unit="rad",
        lo=-6.3,
        hi=6.3,
        reset=True,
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
    mass_kg: float = param(0.17, "racket mass", unit="kg", lo=0.01, hi=2.0, reset=True)


@dataclass(frozen=True)
class RobotParams:
    left: ArmParams = param(_left_arm(), "left arm (y > 0)")
    right: ArmParams = param(_right_arm(), "right arm (y < 0)")
    racket: RacketParams = section(RacketParams, "the racket fixed at each tip")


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


@dataclass(frozen=True)
class BallParams:
    count: int = param(1, "number of balls in play", lo=0, hi=5, step=1)
    launch_height_m: float = param(
        0.45,
        "a ball is introduced this far above the impact point it falls on",
        unit="m",
        lo=0.05,
        hi=2.0,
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
        0.5,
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


@dataclass(frozen=True)
class PlannerParams:
    alpha: float = param(
        0.85,
        "α of the impact model, eq. (3) (separate from world.alpha)",
        lo=0.0,
        hi=1.0,
        step=0.01,
    )
    alpha_learning_rate: float = param(
        0.0,
        "0: α stays as set; > 0: the model's α follows the α the observer measures at each "
        "impact (weight of one measurement)",
        lo=0.0,
        hi=1.0,
        step=0.05,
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
        0.1,
        "how much a throw's flight time may change to keep hits at one racket apart",
        unit="s",
        lo=0.0,
        hi=0.5,
    )
    swing_time_s: float = param(
        0.1,
        "duration of the sinusoidal swing through the impact",
        unit="s",
        lo=0.02,
        hi=0.5,
    )
    racket_speed_max: float = param(
        1.5,
        "peak racket speed the planner allows for when it spaces the balls' arrivals",
        unit="m/s",
        lo=0.1,
        hi=5.0,
    )
    racket_speed_limit: float = param(
        2.5,
        "peak racket speed a move between two hits may need; a ball that would need more "
        "is not taken",
        unit="m/s",
        lo=0.1,
        hi=10.0,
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
    left: tuple[ImpactPoint, ...] = param(
        (
            ImpactPoint((0.45, 0.25, 0.45), (0.0, -0.27, 0.963)),
            ImpactPoint((0.55, 0.25, 0.45), (0.0, -0.27, 0.963)),
            ImpactPoint((0.65, 0.25, 0.45), (0.0, -0.27, 0.963)),
        ),
        "nominal impact points of the left racket",
    )
    right: tuple[ImpactPoint, ...] = param(
        (
            ImpactPoint((0.45, -0.25, 0.45), (0.0, 0.27, 0.963)),
            ImpactPoint((0.55, -0.25, 0.45), (0.0, 0.27, 0.963)),
            ImpactPoint((0.65, -0.25, 0.45), (0.0, 0.27, 0.963)),
        ),
        "nominal impact points of the right racket",
    )


@dataclass(frozen=True)
class ControllerParams:
    """The QP of the report's §III-B, one per arm."""

    solver: str = param(
        "daqp",
        "QP solver (through qpsolvers; osqp keeps its own warm-started workspace)",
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
        "diagonal of Q",
        lo=1e-6,
        hi=10.0,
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
        "b₂ of the separation task: smallest gap between the two rackets' blades and wrists",
        unit="m",
        lo=0.0,
        hi=1.0,
    )
    racket_z_min_m: float = param(
        0.2,
        "b₂ of the workspace task: lowest height of a blade centre",
        unit="m",
        lo=-1.0,
        hi=2.0,
    )
    velocity_scale: float = param(
        1.0,
        "joint velocity bounds as a fraction of the URDF's limits",
        lo=0.05,
        hi=1.0,
        step=0.05,
    )


@dataclass(frozen=True)
class Params:
    """The whole tunable state of a simulation."""

    robot: RobotParams = section(RobotParams, "robot description")
    world: WorldParams = section(WorldParams, "simulated world (truth)")
    balls: BallParams = section(BallParams, "balls and launcher")
    vision: VisionParams = section(VisionParams, "simulated camera")
    observer: ObserverParams = section(ObserverParams, "ball observer")
    planner: PlannerParams = section(PlannerParams, "impact planner")
    controller: ControllerParams = section(ControllerParams, "per-arm QP controller")


# ----------------------------------------------------------------------------------------------
# Introspection, (de)serialisation and validation
# ----------------------------------------------------------------------------------------------

_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _meta(f: dataclasses.Field) -> Meta:
    return f.metadata.get("meta", Meta(""))


def to_dict(obj: Any) -> Any:
    """A JSON-ready copy of a tree (or subtree)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(x) for x in obj]
    return obj


def _format(obj: Any, indent: int) -> str:
    pad = "  " * indent
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{pad}  {json.dumps(k)}: {_format(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(obj, list):
        if all(not isinstance(x, (dict, list)) for x in obj):
            return json.dumps(obj)  # a vector stays on one line
        items = [f"{pad}  {_format(v, indent + 1)}" for v in obj]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(obj, ensure_ascii=False)


def to_json(params: Any) -> str:
    """The tree as JSON text (vectors on one line)."""
    return _format(to_dict(params), 0) + "\n"


def _check_number(key: str, value: Any, meta: Meta, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(key, f"expected a number, got {value!r}")
    if integer:
        if isinstance(value, float) and not value.is_integer():
            raise ParamError(key, f"expected an integer, got {value!r}")
        value = int(value)
    elif not math.isfinite(value):
        raise ParamError(key, f"must be a finite number, got {value!r}")
    if meta.lo is not None and value < meta.lo:
        raise ParamError(key, f"{value!r} is below the minimum {meta.lo} {meta.unit}".rstrip())
    if meta.hi is not None and value > meta.hi:
        raise ParamError(key, f"{value!r} is above the maximum {meta.hi} {meta.unit}".rstrip())
    return value if integer else float(value)


def _convert(key: str, tp: Any, value: Any, meta: Meta, default: Any) -> Any:
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, key, base=default)
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ParamError(key, f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            item = args[0]
            length = meta.length
            if dataclasses.is_dataclass(item):
                if not value:
                    raise ParamError(key, "needs at least one entry")
                defaults = default if isinstance(default, tuple) and default else (item(),)
                return tuple(
                    from_dict(item, v, f"{key}.{i}", base=defaults[min(i, len(defaults) - 1)])
                    for i, v in enumerate(value)
                )
        else:
            item = args[0]
            length = len(args)
        if length is not None and len(value) != length:
            raise ParamError(key, f"expected {length} values, got {len(value)}")
        return tuple(_check_number(f"{key}.{i}", v, meta, item is int) for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamError(key, f"expected true or false, got {value!r}")
        return value
    if tp is int or tp is float:
        return _check_number(key, value, meta, tp is int)
    if tp is str:
        if not isinstance(value, str):
            raise ParamError(key, f"expected a string, got {value!r}")
        if meta.choices is not None and value not in meta.choices:
            raise ParamError(key, f"{value!r} is not one of {', '.join(meta.choices)}")
        return value
    if isinstance(tp, types.UnionType):  # pragma: no cover - not used in the tree yet
        raise ParamError(key, "union types are not supported")
    raise ParamError(key, f"unsupported type {tp!r}")


def from_dict(cls: type, data: Any, path: str = "", *, base: Any = None) -> Any:
    """Build a validated tree of ``cls`` from JSON data.

    Missing keys take their values from ``base`` (the defaults when None); unknown keys,
    wrong types and out-of-range values raise :class:`ParamError` naming the key.
    """
    if not isinstance(data, dict):
        raise ParamError(path, f"expected an object, got {type(data).__name__}")
    base = base if base is not None else cls()
    names = {f.name for f in dataclasses.fields(cls)}
    for k in data:
        if k not in names:
            where = f"{path}.{k}" if path else k
            raise ParamError(where, f"unknown key (allowed: {', '.join(sorted(names))})")
    hints = _hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        key = f"{path}.{f.name}" if path else f.name
        current = getattr(base, f.name)
        if f.name in data:
            values[f.name] = _convert(key, hints[f.name], data[f.name], _meta(f), current)
        else:
            values[f.name] = current
    tree = cls(**values)
    _check_tree(tree, path)
    return tree


def _check_tree(tree: Any, path: str) -> None:
    """Cross-field rules that a single field's range cannot express."""
    if isinstance(tree, ImpactPoint):
        n = tree.normal
        if math.sqrt(sum(c * c for c in n)) < 1e-6:
            raise ParamError(f"{path}.normal", "must not be the zero vector")
    if isinstance(tree, WorldParams):
        for i, (lo, hi) in enumerate(zip(tree.workspace_min, tree.workspace_max, strict=True)):
            if lo >= hi:
                raise ParamError(
                    f"{path}.workspace_max.{i}", f"must exceed workspace_min.{i} ({lo})"
                )
    if isinstance(tree, ControllerParams) and len(tree.joint_weights) == 0:
        raise ParamError(f"{path}.joint_weights", "needs one weight per joint")


def loads(text: str, source: str = "preset") -> Params:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParamError("", f"{source} is not valid JSON: {e}") from None
    return from_dict(Params, data)


def get_value(tree: Any, key: str) -> Any:
    obj = tree
    for part in key.split("."):
        if dataclasses.is_dataclass(obj):
            if part not in {f.name for f in dataclasses.fields(obj)}:
                raise ParamError(key, f"no such key {part!r}")
            obj = getattr(obj, part)
        elif isinstance(obj, tuple):
            try:
                obj = obj[int(part)]
            except (ValueError, IndexError):
                raise ParamError(key, f"no index {part!r}") from None
        else:
            raise ParamError(key, "is not a section")
    return obj


def with_value(tree: Params, key: str, value: Any) -> Params:
    """A new validated tree with ``key`` (dotted, list indices as numbers) set to ``value``."""
    get_value(tree, key)  # the key must exist
    data = to_dict(tree)
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = to_dict(value)
    else:
        node[last] = to_dict(value)
    return from_dict(Params, data)


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"a.b=3"`` → ``("a.b", 3)``; the value is JSON when it parses, a string otherwise."""
    if "=" not in text:
        raise ParamError(text, "expected dotted.key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


@dataclass(frozen=True)
class Leaf:
    """One tunable, as the UI and the CLI see it."""

    key: str
    value: Any
    type: Any
    meta: Meta


def leaves(tree: Any, path: str = "") -> Iterator[Leaf]:
    """Every leaf of a tree, depth first, lists of sections expanded by index."""
    hints = _hints(type(tree))
    for f in dataclasses.fields(tree):
        key = f"{path}.{f.name}" if path else f.name
        value = getattr(tree, f.name)
        tp = hints[f.name]
        if dataclasses.is_dataclass(value):
            yield from leaves(value, key)
        elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
            for i, v in enumerate(value):
                yield from leaves(v, f"{key}.{i}")
        else:
            yield Leaf(key, value, tp, _meta(f))


def field_meta(key: str) -> Meta:
    """The metadata of a dotted key of :class:`Params`."""
    cls: Any = Params
    meta = Meta("")
    for part in key.split("."):
        if part.isdigit():
            continue
        fs = {f.name: f for f in dataclasses.fields(cls)}
        if part not in fs:
            raise ParamError(key, f"no such key {part!r}")
        meta = _meta(fs[part])
        tp = _hints(cls)[part]
        if typing.get_origin(tp) is tuple:
            tp = typing.get_args(tp)[0]
        cls = tp
    return meta


def changed_keys(old: Any, new: Any) -> list[str]:
    """Dotted keys (down to leaves) whose values differ, or that exist in only one tree."""
    a = {leaf.key: leaf.value for leaf in leaves(old)}
    b = {leaf.key: leaf.value for leaf in leaves(new)}
    return sorted(k for k in a.keys() | b.keys() if a.get(k, _MISSING) != b.get(k, _MISSING))


_MISSING = object()
