"""The robot folder's "Find home pose" button (``engine.home`` behind it).

The click only starts a worker thread. The worker builds a *private* DART world of the tree
as it was at the click (never the engine's: only the engine thread touches that) and solves
for both arms' homes there; then it hands the result to the edit worker, which sets both
``robot.*.home`` keys through the runner in one validated tree (like any other edit, checked
by a test world in the engine's thread). Homes apply at the next reset, as the ↻ says.
"""

from __future__ import annotations

import threading
from typing import Any

import viser

from engine.home import find_home, with_homes
from engine.params import ParamError
from engine.runner import Runner

from .edits import Edits, Report


def add_home_button(server: viser.ViserServer, runner: Runner, edits: Edits, report: Report) -> Any:
    """Add the button to the current GUI container; returns its handle."""
    button = server.gui.add_button(
        "Find home pose",
        icon=viser.Icon.TARGET,
        hint="solve for each arm's joint angles that put the blade at its middle nominal "
        "impact point, normal along the nominal normal (robot.left.home, robot.right.home; "
        "they apply at the next reset)",
    )
    busy = threading.Lock()

    @button.on_click
    def _(event: Any) -> None:
        client = event.client
        if not busy.acquire(blocking=False):
            report(client, "a home pose is being searched already", False)
            return
        params, access = runner.params, runner.access

        def work() -> None:
            try:
                homes = find_home(params, access)
            except ParamError as e:
                report(client, f"no home pose: {e.key}: {e.message}", True)
                return
            except Exception as e:  # say it, never kill the thread silently
                report(client, f"home pose search failed: {type(e).__name__}: {e}", True)
                return
            finally:
                busy.release()

            def apply() -> str:
                runner.set_params(with_homes(runner.params, homes))
                errors = ", ".join(
                    f"{h.side} {h.position_error_m * 1000:.2f} mm / {h.angle_error_deg:.2f}°"
                    for h in homes
                )
                return f"home poses set ({errors} from the targets); they apply at the next reset"

            edits.call(apply, client=client)

        threading.Thread(target=work, name="home-solve", daemon=True).start()

    return button
