"""Robustness evaluation, the pure part: conditions (domain randomisation with ranges, drawn
per seed from the seed) and one run as a function of (preset tree, seed, condition,
duration) → the summary ``juggle run --json`` prints. No Ray here: ``engine.distributed``
schedules these runs, ``juggle eval`` and ``juggle tune`` read their numbers.

A condition is a name and a list of settings, each ``key=SPEC`` for a dotted key of the tree:

=====================  ===============================================================
``key=0.003``          a fixed value (any JSON value: ``observer.impact=reinit`` too)
``key=0.3:0.5``        uniform in [0.3, 0.5]
``key=*0.9:1.1``       the preset's own value of ``key`` times a factor uniform in [0.9, 1.1]
``key=*0.9:1.1@other`` the preset's value of ``other`` times that factor
=====================  ===============================================================

written ``NAME:key=SPEC,key=SPEC``; ``A+B`` applies A's settings, then B's. Names are the
built-in :data:`BUILTIN` conditions, those a preset defines in ``meta.conditions``
(``;``-separated definitions) and those defined on the command line.

Each random setting draws from its own generator, seeded by (seed, the key): a run's values
depend on its seed only, so every trial of a study meets the same worlds, and ``noisy+alpha_off``
draws the same α as ``alpha_off`` alone. A run is reproduced by ``juggle run --seed K`` with the
drawn values as ``--set`` (each run's ``set``).
"""

from __future__ import annotations

import json
import math
import re
import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .files import FileAccess
from .params import ParamError, Params, field_meta, get_value, loads, to_json, with_value

NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,39}$")
MAX_SETTINGS = 32
"""settings one condition may have"""

BUILTIN: dict[str, str] = {
    "nominal": "",
    "noisy": "vision.noise_m=0.003,vision.latency_s=0.02,vision.dropout=0.05",
    "alpha_off": "world.alpha=*0.9:1.1@planner.alpha",
    "drag": "world.drag_coefficient=0.3:0.5",
    "launch_spread": "balls.launch_spread_m=0.01:0.03",
}
"""the named conditions every preset has: the camera's σ 3 mm, 20 ms latency and 5 % dropout;
the world's α within ±10 % of the model's; air drag of a ping-pong ball (C_d 0.3–0.5);
balls released up to 1–3 cm off their waiting point"""


class ConditionError(ParamError):
    """A condition that does not parse or names no key of the tree."""


@dataclass(frozen=True)
class Setting:
    """One key of a condition: a fixed value, or a uniform range (absolute, or a factor of
    the preset's value of ``scale_of``)."""

    key: str
    value: Any = None
    """the fixed value (when ``lo`` is None)"""
    lo: float | None = None
    hi: float | None = None
    scale_of: str | None = None
    """lo and hi are factors of the preset's value of this key"""

    @property
    def random(self) -> bool:
        return self.lo is not None

    def spec(self) -> str:
        if not self.random:
            return f"{self.key}={json.dumps(self.value)}"
        rng = f"{self.lo:g}:{self.hi:g}"
        if self.scale_of is None:
            return f"{self.key}={rng}"
        ref = "" if self.scale_of == self.key else f"@{self.scale_of}"
        return f"{self.key}=*{rng}{ref}"

    def draw(self, params: Params, seed: int) -> Any:
        """This setting's value for ``seed`` (clipped into the key's declared range)."""
        if not self.random:
            return self.value
        assert self.lo is not None and self.hi is not None
        rng = np.random.default_rng([seed, zlib.crc32(self.key.encode())])
        x = self.lo + float(rng.random()) * (self.hi - self.lo)
        if self.scale_of is not None:
            x *= float(get_value(params, self.scale_of))
        meta = field_meta(self.key)
        if meta.lo is not None:
            x = max(x, meta.lo)
        if meta.hi is not None:
            x = min(x, meta.hi)
        if isinstance(get_value(params, self.key), int):
            return round(x)
        return x


@dataclass(frozen=True)
class Condition:
    """A named set of :class:`Setting`, applied in order."""

    name: str
    settings: tuple[Setting, ...] = ()

    def spec(self) -> str:
        body = ",".join(s.spec() for s in self.settings)
        return f"{self.name}:{body}" if body else self.name

    def draw(self, params: Params, seed: int) -> list[tuple[str, Any]]:
        """(key, value) of every setting for ``seed``."""
        return [(s.key, s.draw(params, seed)) for s in self.settings]


def _number(text: str, where: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ConditionError(where, f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise ConditionError(where, f"{text!r} is not a finite number")
    return x


def _check_key(key: str, where: str) -> None:
    try:
        get_value(Params(), key)
    except ParamError as e:
        raise ConditionError(where, f"{key!r} is no key of the tree ({e.message})") from None


def parse_setting(text: str, where: str = "--condition") -> Setting:
    """``key=SPEC`` (see the module's docstring)."""
    if "=" not in text:
        raise ConditionError(where, f"{text!r}: expected key=value, key=lo:hi or key=*lo:hi")
    key, spec = (s.strip() for s in text.split("=", 1))
    _check_key(key, where)
    scale_of = None
    body = spec
    if body.startswith("*"):
        body = body[1:]
        body, _, ref = body.partition("@")
        scale_of = ref.strip() or key
        _check_key(scale_of, where)
        if ":" not in body:
            raise ConditionError(where, f"{text!r}: a factor range is *lo:hi")
    if ":" in body and not body.strip().startswith(("[", "{", '"')):
        lo_text, hi_text = body.split(":", 1)
        lo, hi = _number(lo_text, where), _number(hi_text, where)
        if lo > hi:
            raise ConditionError(where, f"{text!r}: lo {lo:g} is above hi {hi:g}")
        if not isinstance(get_value(Params(), key), (int, float)) or isinstance(
            get_value(Params(), key), bool
        ):
            raise ConditionError(where, f"{key}: a range needs a numeric key")
        return Setting(key, lo=lo, hi=hi, scale_of=scale_of)
    try:
        value = json.loads(spec)
    except json.JSONDecodeError:
        value = spec  # a plain string (a choice)
    with_value(Params(), key, value)  # the value must fit the key (raises ParamError)
    return Setting(key, value=value)


def parse_definition(text: str, where: str = "--condition") -> Condition:
    """``NAME:key=SPEC,key=SPEC`` → a condition."""
    name, _, body = text.partition(":")
    name = name.strip()
    if not NAME.match(name):
        raise ConditionError(
            where, f"{name!r} is not a condition name (a letter, then letters, digits, _ or -)"
        )
    parts = [p for p in (x.strip() for x in body.split(",")) if p]
    if len(parts) > MAX_SETTINGS:
        raise ConditionError(where, f"{name}: at most {MAX_SETTINGS} settings")
    return Condition(name, tuple(parse_setting(p, where) for p in parts))


def preset_conditions(params: Params) -> dict[str, Condition]:
    """The conditions a preset defines (``meta.conditions``)."""
    out = {}
    for text in params.meta.conditions.split(";"):
        if text.strip():
            c = parse_definition(text.strip(), "meta.conditions")
            out[c.name] = c
    return out


def known_conditions(params: Params | None = None) -> dict[str, Condition]:
    """The built-in conditions and (overriding them) those of the preset."""
    out = {name: parse_definition(f"{name}:{spec}", "BUILTIN") for name, spec in BUILTIN.items()}
    if params is not None:
        out.update(preset_conditions(params))
    return out


def resolve(text: str, params: Params | None = None) -> Condition:
    """A condition from the command line: ``NAME``, ``A+B`` or ``NAME:key=SPEC,...``."""
    text = text.strip()
    if ":" in text:
        return parse_definition(text)
    known = known_conditions(params)
    settings: list[Setting] = []
    for name in text.split("+"):
        name = name.strip()
        if name not in known:
            raise ConditionError(
                "--condition",
                f"no condition named {name!r} (known: {', '.join(sorted(known))}; "
                "or define one as NAME:key=lo:hi,...)",
            )
        settings.extend(known[name].settings)
    return Condition(text, tuple(settings))


def apply(params: Params, values: Sequence[tuple[str, Any]]) -> Params:
    """``params`` with each (key, value) set, in order (validated like ``--set``)."""
    for key, value in values:
        params = with_value(params, key, value)
    return params


def assignments(values: Sequence[tuple[str, Any]]) -> list[str]:
    """The values as ``juggle run --set`` arguments (JSON: floats round-trip exactly)."""
    return [f"{key}={json.dumps(value)}" for key, value in values]


# ----------------------------------------------------------------------------------------------
# One run
# ----------------------------------------------------------------------------------------------


def run_chunks(
    tree: Params | str,
    seed: int,
    condition: Condition,
    duration: float,
    *,
    chunk_s: float | None = None,
    access: FileAccess | None = None,
) -> Iterator[dict]:
    """Simulate ``duration`` [s] of ``tree`` under ``condition`` with ``seed``; yield the run's
    summary after every ``chunk_s`` of simulated time (the last one covers the whole run).

    The ticks are those of ``juggle run --seed SEED --duration DURATION --set ...`` (the same
    number, in the same order), so the last summary has its numbers."""
    from .simulation import Simulation  # DART: only where a run happens

    params = loads(tree) if isinstance(tree, str) else tree
    values = condition.draw(params, seed)
    params = apply(params, values)
    t0 = time.perf_counter()
    sim = Simulation(params, seed=seed, access=access)
    build_s = time.perf_counter() - t0
    dt = sim.world.dt
    total = round(duration / dt)
    per = total if chunk_s is None else max(1, round(chunk_s / dt))
    done = 0
    while True:
        ticks = min(per, total - done)
        sim.run(ticks * dt)
        done += ticks
        out = sim.summary()
        out["condition"] = condition.name
        out["set"] = assignments(values)
        out["build_time_s"] = round(build_s, 3)
        out["progress"] = done / total if total else 1.0
        yield out
        if done >= total:
            return


def run(
    tree: Params | str,
    seed: int,
    condition: Condition,
    duration: float,
    *,
    access: FileAccess | None = None,
) -> dict:
    """One run's summary (see :func:`run_chunks`)."""
    *_, last = run_chunks(tree, seed, condition, duration, access=access)
    return last


def tree_text(params: Params) -> str:
    """The tree as it travels to a worker (JSON: independent of the worker's pickles)."""
    return to_json(params)


# ----------------------------------------------------------------------------------------------
# What the runs say
# ----------------------------------------------------------------------------------------------

RUN_KEYS = (
    "seed",
    "condition",
    "set",
    "hits",
    "drops",
    "first_drop_s",
    "max_consecutive_hits",
    "landing_error_mm",
    "impact_error_mm",
    "limits",
    "limit_fallbacks",
    "qp_failures",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
)
"""what ``juggle eval`` reports of each run"""

NO_LANDING_MM = 1000.0
"""the landing error counted for a run without a measured landing (no throw was caught)"""


def run_row(summary: dict) -> dict:
    """A run's summary cut to what ``juggle eval`` reports."""
    row = {k: summary.get(k) for k in RUN_KEYS}
    if "worker" in summary:
        row["worker"] = summary["worker"]
    return row


def _pct(values: Sequence[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 3) if len(values) else None


def _peak(run: dict, kind: str) -> float:
    entry = (run.get("limits") or {}).get(kind)
    return float(entry["peak_ratio"]) if entry else 0.0


def _over(run: dict) -> float:
    limits = run.get("limits") or {}
    return max((float(v["over_fraction"]) for v in limits.values() if v), default=0.0)


def _landing(run: dict) -> float:
    m = (run.get("landing_error_mm") or {}).get("median")
    return NO_LANDING_MM if m is None else float(m)


def _impact(run: dict) -> float:
    m = (run.get("impact_error_mm") or {}).get("median")
    return NO_LANDING_MM if m is None else float(m)


@dataclass(frozen=True)
class Objective:
    name: str
    direction: str
    """'maximize' or 'minimize'"""
    doc: str
    value: Callable[[Sequence[dict]], float]


def _mean(f: Callable[[dict], float]) -> Callable[[Sequence[dict]], float]:
    return lambda runs: float(np.mean([f(r) for r in runs])) if runs else 0.0


OBJECTIVES: dict[str, Objective] = {
    o.name: o
    for o in (
        Objective(
            "success_rate",
            "maximize",
            "fraction of runs without a drop",
            _mean(lambda r: float(r["drops"] == 0)),
        ),
        Objective("hits", "maximize", "hits per run (mean)", _mean(lambda r: r["hits"])),
        Objective(
            "max_consecutive_hits",
            "maximize",
            "longest run of hits without a drop (mean over runs)",
            _mean(lambda r: r["max_consecutive_hits"]),
        ),
        Objective("drops", "minimize", "drops per run (mean)", _mean(lambda r: r["drops"])),
        Objective(
            "landing_error_mm",
            "minimize",
            f"median landing error (mean over runs; {NO_LANDING_MM:g} without a landing)",
            _mean(_landing),
        ),
        Objective(
            "impact_error_mm",
            "minimize",
            "median impact error (mean over runs)",
            _mean(_impact),
        ),
        Objective(
            "peak_acceleration",
            "minimize",
            "largest joint acceleration over its limit, of all runs",
            lambda runs: max((_peak(r, "acceleration") for r in runs), default=0.0),
        ),
        Objective(
            "peak_jerk",
            "minimize",
            "largest joint jerk over its limit, of all runs",
            lambda runs: max((_peak(r, "jerk") for r in runs), default=0.0),
        ),
        Objective(
            "limit_over",
            "minimize",
            "fraction of ticks with some limit exceeded (mean over runs)",
            _mean(_over),
        ),
    )
}


def objective(name: str) -> Objective:
    if name not in OBJECTIVES:
        raise ParamError("--objective", f"no objective {name!r} (known: {', '.join(OBJECTIVES)})")
    return OBJECTIVES[name]


def aggregate(runs: Sequence[dict], *, wall_time_s: float | None = None) -> dict:
    """The overall numbers of a set of runs: success rate, the distributions of hits and
    longest runs of hits, landing error, limit usage; with the evaluation's wall time, its
    throughput and its speed-up over running the runs one after the other."""
    hits = [r["hits"] for r in runs]
    consec = [r["max_consecutive_hits"] for r in runs]
    landing = [_landing(r) for r in runs if _landing(r) != NO_LANDING_MM]
    own = sum(float(r["wall_time_s"]) for r in runs)
    sim = sum(float(r["sim_time_s"]) for r in runs)
    out: dict[str, Any] = {
        "runs": len(runs),
        "success_rate": round(OBJECTIVES["success_rate"].value(runs), 4),
        "hits": {
            "median": _pct(hits, 50),
            "p10": _pct(hits, 10),
            "mean": round(float(np.mean(hits)), 3) if hits else None,
        },
        "max_consecutive_hits": {"median": _pct(consec, 50), "p10": _pct(consec, 10)},
        "drops": {"total": int(sum(r["drops"] for r in runs))},
        "landing_error_mm": {"median": _pct(landing, 50), "max": _pct(landing, 100)},
        "peak_ratio": {
            kind: round(max((_peak(r, kind) for r in runs), default=0.0), 4)
            for kind in ("velocity", "acceleration", "jerk")
        },
        "sim_time_s": round(sim, 3),
        "runs_wall_time_s": round(own, 3),
    }
    if wall_time_s is not None:
        out["wall_time_s"] = round(wall_time_s, 3)
        out["throughput"] = {
            "sim_s_per_wall_s": round(sim / wall_time_s, 3) if wall_time_s > 0 else None,
            "runs_per_min": round(60.0 * len(runs) / wall_time_s, 3) if wall_time_s > 0 else None,
        }
        out["wall_over_runs_wall"] = round(wall_time_s / own, 3) if own > 0 else None
    by = {}
    for name in dict.fromkeys(r["condition"] for r in runs):
        mine = [r for r in runs if r["condition"] == name]
        by[name] = {
            "runs": len(mine),
            "success_rate": round(OBJECTIVES["success_rate"].value(mine), 4),
            "hits_median": _pct([r["hits"] for r in mine], 50),
        }
    out["by_condition"] = by
    return out
