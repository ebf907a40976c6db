"""Write the shipped presets (presets/*.json) from the parameter tree's defaults.

Each preset is the full tree: the defaults with the changes listed here. Run
`python tools/make_presets.py` after changing a default that the presets should follow.
The third-party robots (ROBOT_PRESETS: descriptions of the example-robot-data wheel, used
unchanged) get their home poses from `engine.home.find_home`, as `juggle robot home` does.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine.home import find_home, with_homes  # noqa: E402
from engine.params import Params, to_json, with_value  # noqa: E402

ERD = "package://example-robot-data/robots"
HALF_PI = math.pi / 2


def _arms(urdf: str, **per_side: dict) -> dict:
    """``robot.left.*`` / ``robot.right.*`` changes: the same URDF, per-side fields."""
    out: dict = {}
    for side, fields in per_side.items():
        out[f"robot.{side}.urdf"] = urdf
        out.update({f"robot.{side}.{k}": v for k, v in fields.items()})
    return out


# the three-ball cascade's pattern under a Panda's limits: F = 1.0 s, for 0.06 s of swing and
# up to two lane spacings (0.2 m) of quintic move at 4 m/s² with time to spare (see the
# README's measurements); the first balls dropped from the pattern's apex rise g F²/8
CASCADE = {"planner.flight_time_s": 1.0, "balls.launch_height_m": 1.226}

ROBOT_PRESETS: dict[str, dict] = {
    # two copies of the Franka Panda description (real meshes), the racket's handle held
    # between the fingers of the hand
    "panda_pair": {
        "description": "three balls on two Franka Panda arms (example-robot-data meshes), "
        "the rackets held in the hands",
        "balls.count": 3,
        **CASCADE,
        **_arms(
            f"{ERD}/panda_description/urdf/panda.urdf",
            left={
                "base_link": "panda_link0",
                "tip_link": "panda_hand",
                "mount_xyz": [0.0, 0.32, 0.0],
                "racket_xyz": [0.0, 0.0, 0.2],
                "racket_rpy": [-HALF_PI, 0.0, 0.0],
            },
            right={
                "base_link": "panda_link0",
                "tip_link": "panda_hand",
                "mount_xyz": [0.0, -0.32, 0.0],
                "racket_xyz": [0.0, 0.0, 0.2],
                "racket_rpy": [HALF_PI, 0.0, 0.0],
            },
        ),
        "robot.hold": [
            {"name": "panda_finger_joint1", "value": 0.013},
            {"name": "panda_finger_joint2", "value": 0.013},
        ],
    },
    # Rethink Baxter: one URDF with both arms; head and grippers held at 0 (the default)
    "baxter": {
        "description": "three balls on Rethink Baxter (one URDF with both arms), head and "
        "grippers held",
        "balls.count": 3,
        **CASCADE,
        **_arms(
            f"{ERD}/baxter_description/urdf/baxter.urdf",
            left={
                "base_link": "left_arm_mount",
                "tip_link": "left_gripper_base_link",
                "mount_xyz": [-0.1, 0.0, 0.0],
                "racket_xyz": [0.0, 0.0, 0.18],
                "racket_rpy": [HALF_PI, 0.0, 0.0],
            },
            right={
                "base_link": "right_arm_mount",
                "tip_link": "right_gripper_base_link",
                "mount_xyz": [-0.1, 0.0, 0.0],
                "racket_xyz": [0.0, 0.0, 0.18],
                "racket_rpy": [-HALF_PI, 0.0, 0.0],
            },
        ),
        # its URDF's velocity and torque limits; no acceleration or jerk limits are
        # published for Baxter, so the Panda's stand in for them
        **{
            f"robot.{side}.limits.{kind}": []
            for side in ("left", "right")
            for kind in ("velocity", "effort")
        },
    },
}

PRESETS: dict[str, dict] = {
    "one_ball": {
        "description": "one ball thrown back and forth between the rackets (0.6 s flights)",
        "balls.count": 1,
    },
    "two_balls": {
        "description": "two balls on the three lanes (0.6 s flights)",
        "balls.count": 2,
    },
    # three balls under the Panda's limits: 2F/N = 0.667 s between one racket's hits with
    "three_ball_cascade": {
        "description": "the report's three-ball cascade under the Panda's limits (1.0 s "
        "flights, apex 1.2 m above the rackets); the default",
        "balls.count": 3,
        **CASCADE,
    },
    # five balls: 2F/N = 0.6 s between one racket's hits needs F = 1.5 s (the apex 2.8 m
    # above the rackets); moves of up to two lane spacings, 0.17 m
    "five_balls": {
        "description": "five balls on five lanes (1.5 s flights, each racket every 0.6 s): "
        "beyond what a Panda's racket acceleration allows, balls drop and re-enter",
        "balls.count": 5,
        "planner.flight_time_s": 1.5,
        "balls.launch_height_m": 2.76,
        "planner.left": [
            {"position": [x, 0.25, 0.45], "normal": [0.0, -0.16, 0.987]}
            for x in (0.38, 0.465, 0.55, 0.635, 0.72)
        ],
        "planner.right": [
            {"position": [x, -0.25, 0.45], "normal": [0.0, 0.16, 0.987]}
            for x in (0.38, 0.465, 0.55, 0.635, 0.72)
        ],
    },
}


def build(changes: dict) -> Params:
    params = Params()
    for key, value in changes.items():
        params = with_value(params, key, value)
    return params


def main() -> None:
    for name, changes in PRESETS.items():
        (ROOT / "presets" / f"{name}.json").write_text(to_json(build(changes)))
    for name, changes in ROBOT_PRESETS.items():
        params = build(changes)
        params = with_homes(params, find_home(params))
        (ROOT / "presets" / f"{name}.json").write_text(to_json(params))


if __name__ == "__main__":
    main()
