"""The status table of the Run tab, computed so that it does not mislead.

* The **real-time factor** is simulated time over wall time across the last
  :data:`RTF_WINDOW_S` of running (never negative: a reset starts the window again), with a
  note when the engine has been below the set speed for the whole window.
* **QP time** per arm is the median of the solves seen in the last :data:`QP_WINDOW_S`, so
  that one slow solve does not read as the controller's speed.
* **Balls** in play against configured (and waiting to enter), with a warning when more
  balls are configured than the pattern has lanes.
* The engine's last **warning** is shown for :data:`WARNING_S` of simulated time after it
  appeared, with its age; joint-limit violations as counts of control ticks.

:class:`StatusModel` only collects numbers from snapshots and statuses (no viser): tests
drive it directly.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from engine.params import Params
from engine.snapshot import Snapshot, Status

RTF_WINDOW_S = 3.0
"""the real-time factor is measured over this much wall time [s]"""
QP_WINDOW_S = 1.0
"""QP times: the median over this much wall time [s]"""
WARNING_S = 10.0
"""an engine warning is shown this long after it appeared [s of simulated time]"""
BEHIND = 0.9
"""below this fraction of the set speed over the whole window, the engine cannot keep up"""


@dataclass(frozen=True)
class Rates:
    rtf: float | None
    """None until a window's worth of running has been seen"""
    behind: bool


class StatusModel:
    """Smoothed numbers for the status table, fed with every snapshot drawn."""

    def __init__(self) -> None:
        self._runs: deque[tuple[float, float]] = deque()
        """(wall time, sim time) while running"""
        self._qp: deque[tuple[float, float, float]] = deque()
        """(wall time, left µs, right µs)"""
        self._last_t = -math.inf
        self._warning = ""
        self._warning_t = -math.inf

    def record(self, snap: Snapshot, st: Status, wall: float) -> None:
        """One snapshot (and the status with it) seen at wall time ``wall`` [s]."""
        if snap.t < self._last_t:  # a reset: the numbers start again
            self._runs.clear()
            self._qp.clear()
            self._warning, self._warning_t = "", -math.inf
        self._last_t = snap.t
        if st.state == "running":
            if self._runs and self._runs[-1][1] > snap.t:
                self._runs.clear()
            self._runs.append((wall, snap.t))
        else:
            self._runs.clear()  # paused: no rate to speak of
        while self._runs and wall - self._runs[0][0] > RTF_WINDOW_S:
            self._runs.popleft()
        qp = [a.qp_us for a in snap.arms]
        if len(qp) >= 2 and (qp[0] > 0 or qp[1] > 0):
            self._qp.append((wall, qp[0], qp[1]))
        while self._qp and wall - self._qp[0][0] > QP_WINDOW_S:
            self._qp.popleft()
        if snap.warning != self._warning:
            self._warning, self._warning_t = snap.warning, snap.t

    def rates(self, speed: float) -> Rates:
        """The real-time factor over the window, and whether it is below the set speed."""
        if len(self._runs) < 2:
            return Rates(None, False)
        (w0, t0), (w1, t1) = self._runs[0], self._runs[-1]
        if w1 - w0 < 0.5:
            return Rates(None, False)
        rtf = max(t1 - t0, 0.0) / (w1 - w0)
        full = w1 - w0 >= RTF_WINDOW_S * 0.8
        return Rates(rtf, full and rtf < BEHIND * speed)

    def qp_median(self) -> tuple[float, float] | None:
        """Median QP solve time of each arm over the window [µs], None before any solve."""
        if not self._qp:
            return None
        a = np.array([(x[1], x[2]) for x in self._qp])
        return float(np.median(a[:, 0])), float(np.median(a[:, 1]))

    def warning(self, t: float) -> tuple[str, float] | None:
        """The engine's latest warning and its age [s of simulated time], while recent."""
        if not self._warning or t - self._warning_t > WARNING_S:
            return None
        return self._warning, max(t - self._warning_t, 0.0)


def lanes(params: Params) -> int:
    """Lanes of the pattern: the nominal points both rackets have."""
    return min(len(params.planner.left), len(params.planner.right))


def ball_rows(snap: Snapshot, params: Params) -> list[tuple[str, str]]:
    """'balls' row (in play / configured / waiting) and the lane warning, if any."""
    in_play = int(np.count_nonzero(snap.ball_active))
    configured = params.balls.count
    waiting = snap.balls_waiting
    text = f"{in_play} in play of {configured}"
    if waiting:
        text += f" ({waiting} about to enter)"
    rows = [("balls", text)]
    n = lanes(params)
    if configured > n:
        rows.append(
            (
                "**⚠ pattern**",
                f"{configured} balls but only {n} lanes (nominal points per racket): "
                f"the pattern holds {n}; the others keep dropping",
            )
        )
    return rows


def limit_row(snap: Snapshot) -> tuple[str, str]:
    """How often the commanded motion was over a joint limit (control ticks)."""
    overs = {k: v for k, v in snap.limit_overs.items() if v}
    ticks = max(snap.ticks, 1)
    if not overs and not snap.limit_fallbacks:
        return ("joint limits", "never over")
    parts = [f"{k} {v} ({100 * v / ticks:.2g} %)" for k, v in overs.items()]
    text = "over in " + ", ".join(parts) + " of ticks" if parts else "never exceeded"
    if snap.limit_fallbacks:
        text += f"; braked {snap.limit_fallbacks} ticks (not every limit could be met)"
    return ("**⚠ joint limits**" if overs else "joint limits", text)
