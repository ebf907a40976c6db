"""The juggler's engine: world, vision, observer, planner, controller, runner, parameters.

Never imports viser; the dashboard (``webapp``) only reads snapshots and writes parameters.
"""

from .params import ParamError, Params, from_dict, to_dict, to_json, with_value
from .presets import DEFAULT_PRESET, list_presets
from .presets import load as load_preset
from .presets import save as save_preset
from .runner import Runner, Status
from .simulation import PROJECT_ROOT, Simulation, Snapshot

__all__ = [
    "DEFAULT_PRESET",
    "PROJECT_ROOT",
    "ParamError",
    "Params",
    "Runner",
    "Simulation",
    "Snapshot",
    "Status",
    "from_dict",
    "list_presets",
    "load_preset",
    "save_preset",
    "to_dict",
    "to_json",
    "with_value",
]
