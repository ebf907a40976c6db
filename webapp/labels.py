"""Human labels for the tree's keys: what a control, a folder or a message calls a field.

The key stays the field's name everywhere else (hints, presets, ``--set``); a label is the
report's symbol where it has one (k₁, w₁, α, b₂, ...), otherwise the field's name in words
without its unit suffix, and the unit in brackets: ``planner.flight_time_s`` → "flight time
[s]". A few names mean different things in different sections (``alpha``): those are
labelled per section.
"""

from __future__ import annotations

from engine.params import Leaf

BY_KEY: dict[str, str] = {
    "planner.alpha": "α (model)",
    "world.alpha": "α (world)",
    "world.dt_s": "time step Δt",
    "world.drag_coefficient": "air drag C_d",
    "observer.alpha_learning_rate": "α learning rate",
    "observer.alpha_settle_s": "α settle time",
    "observer.alpha_min_updates": "α min. updates",
    "observer.alpha_plausible_min": "α plausible min",
    "observer.alpha_plausible_max": "α plausible max",
    "observer.accel_noise": "process noise (accel.)",
    "observer.gate": "gate (Mahalanobis)",
    "balls.count": "number of balls",
    "robot.default_velocity_limit": "default velocity limit",
}
"""labels of single keys (list indices written as 0)"""

BY_NAME: dict[str, str] = {
    "k1": "k₁ (position)",
    "k1_orientation": "k₁ (normal)",
    "k2": "k₂",
    "w1": "w₁ (weight of ν₁)",
    "w2": "w₂ (weight of ν₂)",
    "manipulability_weight": "η₃ weight (manipulability)",
    "joint_weights": "Q diagonal",
    "joint_margin_rad": "b₂ joint margin",
    "separation_m": "b₂ separation",
    "racket_z_min_m": "b₂ lowest blade",
    "position": "b (x, y, z)",
    "normal": "n (x, y, z)",
    "mount_xyz": "mount (x, y, z)",
    "mount_rpy": "mount (roll, pitch, yaw)",
    "racket_xyz": "racket (x, y, z)",
    "racket_rpy": "racket (roll, pitch, yaw)",
    "workspace_min": "workspace min (x, y, z)",
    "workspace_max": "workspace max (x, y, z)",
    "urdf": "URDF file",
    "rate_hz": "rate",
    "noise_m": "noise σ",
    "max_tilt_deg": "max tilt from n",
}
"""labels of field names, in any section"""

FOLDERS: dict[str, str] = {
    "robot": "Robot",
    "world": "World (truth)",
    "balls": "Balls and launcher",
    "vision": "Camera",
    "observer": "Observer (Kalman)",
    "planner": "Planner",
    "controller": "Controller (QP)",
    "metrics": "Metrics",
    "left": "left arm",
    "right": "right arm",
    "limits": "limits",
    "racket": "racket",
    "hold": "held joints",
}
"""folder labels by section name"""

ADVANCED = "advanced"
"""the sub-folder of each section that holds its rarely changed fields"""

_UNIT_SUFFIXES = ("_m", "_s", "_deg", "_hz", "_kg", "_rad")


def words(name: str) -> str:
    """``flight_time_s`` → "flight time" (the unit suffix dropped: the unit is shown)."""
    for suffix in _UNIT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return name.replace("_", " ")


def _generic_key(key: str) -> str:
    return ".".join("0" if p.isdigit() else p for p in key.split("."))


def base_label(leaf: Leaf) -> str:
    """The field's label without its unit or marks."""
    generic = _generic_key(leaf.key)
    if generic in BY_KEY:
        return BY_KEY[generic]
    name = leaf.key.rsplit(".", 1)[-1]
    return BY_NAME.get(name, words(name))


def label(leaf: Leaf) -> str:
    """The control's label: the field's label, its unit, and ↻ when it waits for a reset."""
    text = base_label(leaf)
    if leaf.meta.unit:
        text += f" [{leaf.meta.unit}]"
    return f"{text} ↻" if leaf.meta.reset else text


def folder_label(part: str) -> str:
    """A folder's label from its part of the key (``left #0`` → "left #1 (lane 1)" under the
    planner is handled by :func:`list_folder_label`)."""
    return FOLDERS.get(part, words(part))


def list_folder_label(section: str, name: str, index: int) -> str:
    """Folder of entry ``index`` of a list of sections: the planner's nominal points are
    lanes (numbered from 1, as in the 3D view), other lists are numbered from 1 too."""
    if section == "planner" and name in ("left", "right"):
        return f"{name} b{_sub(index + 1)} (lane {index + 1})"
    return f"{folder_label(name)} #{index + 1}"


def _sub(n: int) -> str:
    return str(n).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def element_label(leaf: Leaf, index: int) -> str:
    """Label of element ``index`` of a per-joint list."""
    unit = f" [{leaf.meta.unit}]" if leaf.meta.unit else ""
    return f"joint {index + 1}{unit}"


def key_label(key: str, leaf: Leaf | None = None) -> str:
    """How a message names a key: its label, with the key for reference."""
    if leaf is None:
        return key
    return f"{base_label(leaf)} ({key})"
