"""Live plots (viser's uPlot): what the controller does and how well.

Hits with drops on their own axis; per arm, the blade's position and normal errors (what k₁
acts on) and the highest joint acceleration and jerk as fractions of their limits; per throw
the landing error, per hit the impact error; per arm the QP solve time (median), the
manipulability and the slack norms. Every axis has its unit; everything starts again at a
reset.

Samples are taken from every drawn snapshot into fixed-length ring buffers (a value per
:attr:`Plots.sample_period`: the median or the largest of the snapshots since the last, as
suits the quantity), and the charts are refreshed a few times a second. Each tab has its own
charts (:meth:`Plots.add_view`, so that each can place its plot panel to suit its window);
they show the same buffers.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser.uplot as uplot

from engine.snapshot import Snapshot

LEFT, RIGHT = "#d9402f", "#3373e6"
LEFT_2, RIGHT_2 = "#f08c00", "#0ca678"
"""the second quantity of each arm (ν₂, jerk): another hue, dashed"""
DASH = (6.0, 4.0)


@dataclass
class _Series:
    label: str
    stroke: str
    dash: tuple[float, ...] | None = None
    scale: str = "y"
    points: bool = False


@dataclass
class _Chart:
    title: str
    unit: str
    """the y axis' unit (its label)"""
    series: tuple[_Series, ...]
    per_event: bool = False
    """one sample per event (a hit), not per sample period"""
    right_unit: str | None = None
    """a second y axis on the right ("drops")"""
    x: deque = field(default_factory=deque)
    ys: list[deque] = field(default_factory=list)


def _uplot_series(chart: _Chart) -> tuple[uplot.Series, ...]:
    out: list[uplot.Series] = [uplot.Series(label="t [s]")]
    for s in chart.series:
        spec = uplot.Series(label=s.label, stroke=s.stroke, width=1.5, scale=s.scale)
        if s.dash:
            spec["dash"] = s.dash
        if s.points:
            spec["points"] = {"show": True, "size": 4}
        out.append(spec)
    return tuple(out)


def _axes(chart: _Chart) -> tuple[uplot.Axis, ...]:
    grid = {"stroke": "#e9ecef", "width": 1}
    axes: list[uplot.Axis] = [
        uplot.Axis(label="t [s]", labelSize=14, size=30, grid=grid),
        uplot.Axis(
            scale="y", label=chart.unit, labelSize=14, size=44, grid=grid, ticks={"show": False}
        ),
    ]
    if chart.right_unit is not None:
        axes.append(
            uplot.Axis(
                scale="right",
                side=1,
                label=chart.right_unit,
                labelSize=14,
                size=36,
                grid={"show": False},
                ticks={"show": False},
                stroke="#e03131",
            )
        )
    return tuple(axes)


def chart_specs() -> dict[str, _Chart]:
    """The charts, in the order shown."""
    return {
        "hits": _Chart(
            "Hits, and drops (right axis)",
            "hits",
            (
                _Series("hits", "#2f9e44"),
                _Series("consecutive", "#868e96"),
                _Series("drops", "#e03131", scale="right"),
            ),
            right_unit="drops",
        ),
        "position": _Chart(
            "Blade position error (k₁ acts on it)",
            "mm",
            (_Series("left", LEFT), _Series("right", RIGHT)),
        ),
        "normal": _Chart(
            "Blade normal error (k₁ normal acts on it)",
            "deg",
            (_Series("left", LEFT), _Series("right", RIGHT)),
        ),
        "limits": _Chart(
            "Highest joint acceleration, jerk / limit",
            "× limit",
            (
                _Series("accel. left", LEFT),
                _Series("accel. right", RIGHT),
                _Series("jerk left", LEFT_2, DASH),
                _Series("jerk right", RIGHT_2, DASH),
            ),
        ),
        "landing": _Chart(
            "Landing error per throw (arrival vs aim)",
            "mm",
            (_Series("landing error", "#1098ad", points=True),),
            per_event=True,
        ),
        "impact": _Chart(
            "Impact error per hit (ball vs plan)",
            "mm",
            (_Series("impact error", "#7048e8", points=True),),
            per_event=True,
        ),
        "qp": _Chart(
            "QP solve time (median of each sample)",
            "µs",
            (_Series("left", LEFT), _Series("right", RIGHT)),
        ),
        "manip": _Chart(
            "Manipulability √det(JJᵀ)",
            "m³",
            (_Series("left", LEFT), _Series("right", RIGHT)),
        ),
        "slack": _Chart(
            "Slack norms ‖ν₁‖ (solid), ‖ν₂‖ (dashed)",
            "m/s, 1/s",
            (
                _Series("‖ν₁‖ left", LEFT),
                _Series("‖ν₁‖ right", RIGHT),
                _Series("‖ν₂‖ left", LEFT_2, DASH),
                _Series("‖ν₂‖ right", RIGHT_2, DASH),
            ),
        ),
    }


class Plots:
    """The buffers, and the charts of every tab that shows them."""

    def __init__(self, *, window_s: float = 30.0, sample_hz: float = 10.0) -> None:
        self.sample_period = 1.0 / sample_hz
        n = int(window_s * sample_hz)
        self.charts = chart_specs()
        for chart in self.charts.values():
            length = 300 if chart.per_event else n
            chart.x = deque(maxlen=length)
            chart.ys = [deque(maxlen=length) for _ in chart.series]
        self.views: dict[Any, dict[str, Any]] = {}
        """view key (a tab) → chart name → uPlot handle"""
        self._lock = threading.RLock()
        self._last_sample = -math.inf
        self._last_t = -math.inf
        self._hits = 0
        self._acc: dict[str, list[tuple[float, ...]]] = {}
        self._dirty: set[Any] = set()

    # -- views ---------------------------------------------------------------------------------

    def add_view(self, gui: Any, key: Any) -> None:
        """Add every chart to ``gui``'s current container (a tab's plot panel)."""
        handles = {}
        for name, chart in self.charts.items():
            handles[name] = gui.add_uplot(
                data=self._data(chart),
                series=_uplot_series(chart),
                title=chart.title,
                scales={
                    "x": uplot.Scale(time=False),
                    "y": uplot.Scale(auto=True),
                    "right": uplot.Scale(auto=True),
                },
                legend=uplot.Legend(show=True),
                axes=_axes(chart),
                height=160,
                padding=(14, 8, 0, 0),
            )
        with self._lock:
            self.views[key] = handles

    def remove_view(self, key: Any) -> None:
        with self._lock:
            self.views.pop(key, None)
            self._dirty.discard(key)

    # -- recording -----------------------------------------------------------------------------

    def clear(self) -> None:
        with self._lock:
            for chart in self.charts.values():
                chart.x.clear()
                for y in chart.ys:
                    y.clear()
            self._last_sample = -math.inf
            self._hits = 0
            self._acc = {}
            self._dirty = set(self.views)

    def record(self, snap: Snapshot) -> None:
        """Take what the charts need from a snapshot (call it with every new one)."""
        with self._lock:
            self._record(snap)

    def _record(self, snap: Snapshot) -> None:
        t = float(snap.t)
        if t < self._last_t:  # a reset: every chart starts again
            self.clear()
        self._last_t = t
        if snap.hits > self._hits:
            if snap.last_impact_error_mm is not None:
                self._add("impact", t, (snap.last_impact_error_mm,))
            if snap.last_landing_error_mm is not None:
                self._add("landing", t, (snap.last_landing_error_mm,))
        self._hits = snap.hits
        left, right = snap.arms[0], snap.arms[1]
        if left.qp_us > 0 or right.qp_us > 0:  # the controllers have run
            acc = self._acc
            acc.setdefault("qp", []).append((left.qp_us, right.qp_us))
            acc.setdefault("position", []).append(
                (left.position_error * 1000, right.position_error * 1000)
            )
            acc.setdefault("normal", []).append(
                (math.degrees(left.normal_error), math.degrees(right.normal_error))
            )
            lr, rr = left.limit_ratios, right.limit_ratios
            acc.setdefault("limits", []).append(
                (
                    lr.get("acceleration", 0.0),
                    rr.get("acceleration", 0.0),
                    lr.get("jerk", 0.0),
                    rr.get("jerk", 0.0),
                )
            )
        if t - self._last_sample < self.sample_period:
            return
        self._last_sample = t
        self._add("hits", t, (snap.hits, snap.consecutive, snap.drops))
        acc, self._acc = self._acc, {}
        if "qp" in acc:
            self._add("qp", t, tuple(np.median(np.array(acc["qp"]), axis=0)))
            self._add("position", t, tuple(np.max(np.array(acc["position"]), axis=0)))
            self._add("normal", t, tuple(np.max(np.array(acc["normal"]), axis=0)))
            self._add("limits", t, tuple(np.max(np.array(acc["limits"]), axis=0)))
            self._add("manip", t, (left.manipulability, right.manipulability))
            self._add("slack", t, (left.nu1, right.nu1, left.nu2, right.nu2))

    def _add(self, key: str, t: float, values: tuple[float, ...]) -> None:
        chart = self.charts[key]
        chart.x.append(t)
        for y, v in zip(chart.ys, values, strict=True):
            y.append(float(v) if v is not None and np.isfinite(v) else 0.0)
        self._dirty = set(self.views)

    # -- showing -------------------------------------------------------------------------------

    @staticmethod
    def _data(chart: _Chart) -> tuple[np.ndarray, ...]:
        return (np.array(chart.x, dtype=float), *(np.array(y, dtype=float) for y in chart.ys))

    def push(self) -> None:
        """Send the buffers to the charts of every tab (if anything changed)."""
        with self._lock:
            dirty, self._dirty = self._dirty, set()
            views = [(k, self.views[k]) for k in dirty if k in self.views]
            data = {name: self._data(chart) for name, chart in self.charts.items()}
        for _, handles in views:
            for name, handle in handles.items():
                try:
                    handle.data = data[name]
                except Exception:  # a tab that has just gone: its handles with it
                    break
