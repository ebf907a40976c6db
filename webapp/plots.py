"""Live plots (viser's uPlot): hits and drops, impact error, QP time, manipulability, slacks.

Samples are taken from snapshots at a modest rate into fixed-length ring buffers and the
charts are refreshed a few times a second; both cost next to nothing next to the engine.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from engine.snapshot import Snapshot

LEFT, RIGHT = "#d9402f", "#3373e6"


@dataclass
class _Chart:
    title: str
    labels: tuple[str, ...]
    strokes: tuple[str, ...]
    dashes: tuple[tuple[float, ...] | None, ...] | None = None
    log: bool = False
    """log y axis (for timings, whose rare spikes would flatten everything else)"""
    handle: Any = None
    x: deque = field(default_factory=deque)
    ys: list[deque] = field(default_factory=list)


def _series(chart: _Chart) -> tuple[uplot.Series, ...]:
    out: list[uplot.Series] = [uplot.Series(label="t [s]")]
    for i, (lab, stroke) in enumerate(zip(chart.labels, chart.strokes, strict=True)):
        s = uplot.Series(label=lab, stroke=stroke, width=1.5)
        if chart.dashes and chart.dashes[i]:
            s["dash"] = chart.dashes[i]
        out.append(s)
    return tuple(out)


class Plots:
    """The charts, and the buffers that feed them."""

    def __init__(
        self, server: viser.ViserServer, *, window_s: float = 30.0, sample_hz: float = 10.0
    ) -> None:
        self.sample_period = 1.0 / sample_hz
        n = int(window_s * sample_hz)
        dash = (5.0, 4.0)
        self.charts = {
            "hits": _Chart(
                "Hits and drops",
                ("hits", "drops", "consecutive"),
                ("#2f9e44", "#e03131", "#868e96"),
            ),
            "error": _Chart("Impact error [mm]", ("planned vs actual",), ("#7048e8",)),
            "qp": _Chart("QP solve time [µs]", ("left", "right"), (LEFT, RIGHT), log=True),
            "manip": _Chart("Manipulability √det(JJᵀ)", ("left", "right"), (LEFT, RIGHT)),
            "slack": _Chart(
                "Slack norms",
                ("‖ν₁‖ left", "‖ν₁‖ right", "ν₂ left", "ν₂ right"),
                (LEFT, RIGHT, LEFT, RIGHT),
                (None, None, dash, dash),
            ),
        }
        for key, chart in self.charts.items():
            length = 200 if key == "error" else n
            chart.x = deque(maxlen=length)
            chart.ys = [deque(maxlen=length) for _ in chart.labels]
            chart.handle = server.gui.add_uplot(
                data=tuple(np.zeros(1) for _ in range(len(chart.labels) + 1)),
                series=_series(chart),
                title=chart.title,
                scales={
                    "x": uplot.Scale(time=False),
                    "y": uplot.Scale(distr=3, log=10) if chart.log else uplot.Scale(auto=True),
                },
                legend=uplot.Legend(show=True),
                axes=(uplot.Axis(), uplot.Axis(size=60, ticks=uplot.Axis_Ticks(show=False))),
                height=150,
            )
        self._last_sample = -np.inf
        self._last_t = -np.inf
        self._hits = 0
        self._dirty = False

    def clear(self) -> None:
        for chart in self.charts.values():
            chart.x.clear()
            for y in chart.ys:
                y.clear()
        self._last_sample = -np.inf
        self._hits = 0

    def record(self, snap: Snapshot) -> None:
        """Take what the charts need from a snapshot (call it with every new one)."""
        t = float(snap.t)
        if t < self._last_t:  # a reset
            self.clear()
        self._last_t = t
        if snap.hits > self._hits and snap.last_impact_error_mm is not None:
            self._add("error", t, (snap.last_impact_error_mm,))
        self._hits = snap.hits
        if t - self._last_sample < self.sample_period:
            return
        self._last_sample = t
        left, right = snap.arms[0], snap.arms[1]
        self._add("hits", t, (snap.hits, snap.drops, snap.consecutive))
        self._add("qp", t, (left.qp_us, right.qp_us))
        self._add("manip", t, (left.manipulability, right.manipulability))
        self._add("slack", t, (left.nu1, right.nu1, left.nu2, right.nu2))

    def _add(self, key: str, t: float, values: tuple[float, ...]) -> None:
        chart = self.charts[key]
        chart.x.append(t)
        for y, v in zip(chart.ys, values, strict=True):
            y.append(float(v) if v is not None and np.isfinite(v) else 0.0)
        if chart.log:  # a log axis cannot show 0 (no solve yet)
            for y in chart.ys:
                y[-1] = max(y[-1], 0.1)
        self._dirty = True

    def push(self) -> None:
        """Send the buffers to the charts (if anything changed)."""
        if not self._dirty:
            return
        self._dirty = False
        for chart in self.charts.values():
            if len(chart.x) < 2:
                continue
            chart.handle.data = (np.array(chart.x), *(np.array(y) for y in chart.ys))
