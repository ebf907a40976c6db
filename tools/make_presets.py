"""Write the shipped presets (presets/*.json) from the parameter tree's defaults.

Each preset is the full tree: the defaults with the changes listed here. Run
`python tools/make_presets.py` after changing a default that the presets should follow.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine.params import Params, to_json, with_value  # noqa: E402

PRESETS: dict[str, dict] = {
    "one_ball": {"balls.count": 1},
    "two_balls": {"balls.count": 2},
    "three_ball_cascade": {"balls.count": 3},
    "five_balls": {
        "balls.count": 5,
        "planner.flight_time_s": 0.8,
        "balls.launch_height_m": 0.78,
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


def main() -> None:
    for name, changes in PRESETS.items():
        params = Params()
        for key, value in changes.items():
            params = with_value(params, key, value)
        (ROOT / "presets" / f"{name}.json").write_text(to_json(params))


if __name__ == "__main__":
    main()
