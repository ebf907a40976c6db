"""The one typed parameter tree (``schema``) and the machinery that drives it (``tree``).

Trees are frozen: a change produces a new, validated tree (:func:`with_value`), which the
runner swaps in at a tick boundary. Importing this package imports neither DART nor numba.
"""

from __future__ import annotations

from typing import Any

from . import tree
from .schema import (
    ArmParams,
    BallParams,
    ControllerParams,
    HeldJoint,
    ImpactPoint,
    MetricsParams,
    ObserverParams,
    Params,
    PlannerParams,
    RacketParams,
    RobotParams,
    VisionParams,
    WorldParams,
    migrate,
)
from .tree import (
    Leaf,
    Meta,
    ParamError,
    changed_keys,
    from_dict,
    get_value,
    leaves,
    parse_assignment,
    parse_json,
    to_dict,
    to_json,
    with_value,
)


def field_meta(key: str) -> Meta:
    """The metadata of a dotted key of :class:`Params`."""
    return tree.field_meta(Params, key)


def loads(text: str | bytes, source: str = "preset") -> Params:
    """A validated tree from preset JSON (bounded in size and depth; older keys moved)."""
    return from_dict(Params, migrate(parse_json(text, source)))


def reset_keys(old: Any, new: Any) -> list[str]:
    """The changed keys between two trees that take effect only at a reset."""
    return [k for k in changed_keys(old, new) if field_meta(k).reset]


__all__ = [
    "ArmParams",
    "BallParams",
    "ControllerParams",
    "HeldJoint",
    "ImpactPoint",
    "Leaf",
    "Meta",
    "MetricsParams",
    "ObserverParams",
    "ParamError",
    "Params",
    "PlannerParams",
    "RacketParams",
    "RobotParams",
    "VisionParams",
    "WorldParams",
    "changed_keys",
    "field_meta",
    "from_dict",
    "get_value",
    "leaves",
    "loads",
    "parse_assignment",
    "parse_json",
    "reset_keys",
    "to_dict",
    "to_json",
    "with_value",
]
