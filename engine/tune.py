"""Automatic tuning: an Optuna study over chosen keys of the parameter tree, each trial's runs
(seeds × conditions, as ``juggle eval`` has them) on Ray (:mod:`engine.distributed`).

* **The search space** is a list of keys with ranges: the tree's declared ``lo``/``hi`` unless
  given (``KEY=LO:HI``), on a log scale where the range spans three decades or more (as the
  dashboard shows such a field with a number input) or when asked (``KEY=LO:HI:log``); an
  integer key samples integers, a key with choices samples among them. Default: the
  controller's gains and weights and the planner's timing (:data:`DEFAULT_KEYS`).
* **Objectives** are those of :data:`engine.evaluate.OBJECTIVES`. One objective: TPE, and a
  trial whose runs report a poor value so far is pruned (each run yields its summary every
  ``report_every`` simulated seconds; the trial reports the objective over its runs at each
  step and Optuna's percentile pruner stops the bottom quarter). Several: NSGA-II (or TPE)
  for a Pareto front, no pruning (Optuna prunes single-objective studies only).
* **The study lives in Optuna's RDB storage**: ``studies/NAME.db`` (SQLite) by default, any
  SQLAlchemy URL with ``--storage``. Its configuration (the preset tree, keys, objectives,
  conditions, seeds, duration) is kept in the study's user attributes when it is created;
  a later call with the same name adds trials to it with that configuration (an option that
  contradicts it is refused). A new study's first trial is the preset itself (enqueued).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import evaluate, presets
from .distributed import Bar, RunSpec, Scheduler, connect
from .evaluate import Condition, Objective
from .files import PROJECT_ROOT
from .params import ParamError, Params, field_meta, get_value, loads, to_json
from .params.schema import PresetMeta

STUDY_DIR = PROJECT_ROOT / "studies"
"""where the default SQLite storages live (one file per study; gitignored)"""
CONFIG_ATTR = "juggle"
"""the study user attribute holding its configuration"""
DEFAULT_KEYS = (
    "controller.k1",
    "controller.k1_orientation",
    "controller.k2",
    "controller.w1",
    "controller.w2",
    "controller.manipulability_weight",
    "planner.swing_time_s",
    "planner.commit_time_s",
    "planner.flight_time_adjust_s",
    "planner.freeze_time_s",
    "planner.timing_margin_s",
)
DEFAULT_OBJECTIVES = ("max_consecutive_hits",)
"""the longest run of hits without a drop: it equals the hits of a run without a drop, and a
drop halves it where the hits hardly change (a dropped ball is back within seconds)"""
DEFAULT_SEEDS = 2
DEFAULT_DURATION_S = 20.0
DEFAULT_TRIALS = 10
REPORTS_PER_RUN = 4
"""a trial reports its objective this many times per run (for pruning), unless told"""
TPE_STARTUP_TRIALS = 5
"""TPE samples at random until this many trials are complete"""
PRUNE_PERCENTILE = 75.0
"""a trial is pruned when its value so far is in the bottom 100 − this percent of the trials
at the same step"""
PRUNE_STARTUP_TRIALS = 2
"""no pruning before this many trials are complete"""
DECADES_FOR_LOG = 3.0
"""a range spanning this many decades or more is searched on a log scale"""


def _optuna() -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


# ----------------------------------------------------------------------------------------------
# The search space
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamRange:
    """One key of the search space."""

    key: str
    lo: float | None = None
    hi: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple[str, ...] | None = None

    def distribution(self) -> Any:
        d = _optuna().distributions
        if self.choices is not None:
            return d.CategoricalDistribution(self.choices)
        if self.integer:
            return d.IntDistribution(int(self.lo), int(self.hi), log=self.log)
        return d.FloatDistribution(float(self.lo), float(self.hi), log=self.log)

    def spec(self) -> str:
        if self.choices is not None:
            return self.key
        return f"{self.key}={self.lo!r}:{self.hi!r}" + (":log" if self.log else "")


def parse_param(text: str) -> ParamRange:
    """``KEY``, ``KEY=LO:HI`` or ``KEY=LO:HI:log`` (a number key, or a key with choices)."""
    key, _, spec = (s.strip() for s in text.partition("="))
    where = f"--param {key}"
    try:
        value = get_value(Params(), key)
        meta = field_meta(key)
    except ParamError as e:
        raise ParamError(where, f"{key!r} is no key of the tree ({e.message})") from None
    if isinstance(value, str):
        if not meta.choices:
            raise ParamError(where, "a text key without choices cannot be searched")
        if spec:
            raise ParamError(where, f"a key with choices takes no range ({meta.choices})")
        return ParamRange(key, choices=tuple(meta.choices))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(where, "only number keys (or list elements: KEY.i) and choices")
    integer = isinstance(value, int)
    lo, hi, log = meta.lo, meta.hi, None
    if spec:
        parts = spec.split(":")
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
            raise ParamError(where, f"{spec!r}: expected LO:HI or LO:HI:log")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ParamError(where, f"{spec!r}: LO and HI must be numbers") from None
        log = len(parts) == 3
        if (meta.lo is not None and lo < meta.lo) or (meta.hi is not None and hi > meta.hi):
            raise ParamError(where, f"{lo:g}:{hi:g} leaves the key's range {meta.lo}…{meta.hi}")
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ParamError(where, "needs a range LO:HI with LO < HI (the tree declares none)")
    if log is None:
        log = lo > 0 and hi / lo >= 10**DECADES_FOR_LOG
    if log and lo <= 0:
        raise ParamError(where, "a log scale needs LO > 0")
    return ParamRange(key, lo, hi, log=log, integer=integer)


def trial_tree(base: Params, values: dict[str, Any]) -> Params:
    """The base tree with a trial's values (validated: may raise ParamError)."""
    return evaluate.apply(base, sorted(values.items()))


# ----------------------------------------------------------------------------------------------
# Studies and their storage
# ----------------------------------------------------------------------------------------------


def default_storage(study: str, directory: Path | None = None) -> str:
    directory = STUDY_DIR if directory is None else directory
    directory.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{(directory / f'{study}.db').resolve()}"


def check_study_name(name: str) -> None:
    if not presets.NAME_PATTERN.match(name or ""):
        raise ParamError(
            "--study", f"{name!r}: letters, digits, '_' and '-', starting with a letter or digit"
        )


_STORAGES: dict[str, Any] = {}


def storage_for(url: str) -> Any:
    """One Optuna storage object per URL for this process (a new one costs an engine, its
    connections and a schema check: a tenth of a second and more)."""
    if url not in _STORAGES:
        _STORAGES[url] = _optuna().storages.RDBStorage(url)
    return _STORAGES[url]


def list_studies(directory: Path | None = None) -> list[tuple[str, str]]:
    """(study name, storage URL) of every study in the default storages of ``directory``."""
    optuna = _optuna()
    directory = STUDY_DIR if directory is None else directory
    out = []
    for path in sorted(Path(directory).glob("*.db")):
        url = f"sqlite:///{path.resolve()}"
        try:
            names = optuna.study.get_all_study_names(storage=storage_for(url))
        except Exception:  # not an Optuna file
            continue
        out.extend((n, url) for n in names)
    return out


@dataclass
class Config:
    """What a study searches and how its trials are run (kept in the study)."""

    preset: str
    tree: str
    params: list[str]
    objectives: list[str]
    conditions: list[str]
    seeds: list[int]
    duration: float
    report_every: float
    sampler: str
    population: int
    created: str = ""

    def to_json(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_json(cls, data: dict) -> Config:
        return cls(**{k: data[k] for k in cls.__dataclass_fields__ if k in data})

    @property
    def base(self) -> Params:
        return loads(self.tree, source="the study's preset")

    @property
    def ranges(self) -> list[ParamRange]:
        return [parse_param(p) for p in self.params]

    def condition_objects(self) -> list[Condition]:
        base = self.base
        return [evaluate.resolve(c, base) for c in self.conditions]

    def objective_objects(self) -> list[Objective]:
        return [evaluate.objective(n) for n in self.objectives]


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _sampler(config: Config) -> Any:
    optuna = _optuna()
    if config.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=config.population)
    return optuna.samplers.TPESampler(n_startup_trials=TPE_STARTUP_TRIALS)


def _pruner(config: Config) -> Any:
    optuna = _optuna()
    if len(config.objectives) > 1:
        return optuna.pruners.NopPruner()
    return optuna.pruners.PercentilePruner(
        PRUNE_PERCENTILE, n_startup_trials=PRUNE_STARTUP_TRIALS, n_warmup_steps=0
    )


def load_study(name: str, storage: str) -> tuple[Any, Config]:  # storage: a URL
    """An existing study of ours and its configuration."""
    optuna = _optuna()
    url = storage
    storage = storage_for(url)
    if name not in optuna.study.get_all_study_names(storage):
        raise ParamError("--study", f"no study {name!r} in {url}")
    probe = optuna.load_study(study_name=name, storage=storage)
    data = probe.user_attrs.get(CONFIG_ATTR)
    if not isinstance(data, dict):
        raise ParamError("--study", f"study {name!r} was not made by juggle tune")
    config = Config.from_json(data)
    study = optuna.load_study(
        study_name=name, storage=storage, sampler=_sampler(config), pruner=_pruner(config)
    )
    return study, config


def open_study(name: str, storage: str, wanted: dict[str, Any]) -> tuple[Any, Config, bool]:
    """Load study ``name`` (checking that ``wanted``'s given options agree with it) or create
    it from ``wanted`` (None: the default). Returns (study, config, created)."""
    optuna = _optuna()
    check_study_name(name)
    existing = set(optuna.study.get_all_study_names(storage_for(storage)))
    if name in existing:
        study, config = load_study(name, storage)
        stored = config.to_json()
        for key, value in wanted.items():
            if value is not None and key in stored and value != stored[key]:
                shown = stored[key] if key != "tree" else "(its preset tree)"
                raise ParamError(
                    f"--{key.replace('_', '-')}",
                    f"study {name!r} was created with {shown}; give the same or leave it out "
                    "to add trials to it, or start another --study",
                )
        return study, config, False
    objectives = wanted.get("objectives") or list(DEFAULT_OBJECTIVES)
    for o in objectives:
        evaluate.objective(o)
    duration = wanted.get("duration") or DEFAULT_DURATION_S
    sampler = wanted.get("sampler") or "auto"
    if sampler == "auto":
        sampler = "tpe" if len(objectives) == 1 else "nsga2"
    tree = wanted.get("tree")
    if tree is None:
        tree = to_json(presets.load(presets.DEFAULT_PRESET))
    config = Config(
        preset=wanted.get("preset") or presets.DEFAULT_PRESET,
        tree=tree,
        params=[r.spec() for r in (parse_param(p) for p in wanted.get("params") or DEFAULT_KEYS)],
        objectives=list(objectives),
        conditions=wanted.get("conditions") or ["nominal"],
        seeds=wanted.get("seeds") or list(range(DEFAULT_SEEDS)),
        duration=duration,
        report_every=wanted.get("report_every") or duration / REPORTS_PER_RUN,
        sampler=sampler,
        population=max(4, min(50, int(wanted.get("trials") or DEFAULT_TRIALS))),
        created=_now(),
    )
    config.condition_objects()  # every condition must resolve now
    directions = [evaluate.objective(o).direction for o in objectives]
    try:
        study = optuna.create_study(
            study_name=name,
            storage=storage_for(storage),
            directions=directions,
            sampler=_sampler(config),
            pruner=_pruner(config),
        )
    except optuna.exceptions.DuplicatedStudyError:  # another machine created it just now
        time.sleep(1.0)  # let it store the configuration
        return open_study(name, storage, wanted)
    study.set_user_attr(CONFIG_ATTR, config.to_json())
    base = config.base
    start = {}
    for r in config.ranges:
        v = get_value(base, r.key)
        inside = v in r.choices if r.choices is not None else r.lo <= v <= r.hi
        if inside:
            start[r.key] = v
    study.enqueue_trial(start, user_attrs={"baseline": True})
    return study, config, True


# ----------------------------------------------------------------------------------------------
# Running trials
# ----------------------------------------------------------------------------------------------


@dataclass
class _TrialRun:
    trial: Any
    jobs: list
    reported: int = 0
    started: float = 0.0


def _compact(row: dict) -> dict:
    landing = (row.get("landing_error_mm") or {}).get("median")
    return {
        "seed": row["seed"],
        "condition": row["condition"],
        "hits": row["hits"],
        "drops": row["drops"],
        "max_consecutive_hits": row["max_consecutive_hits"],
        "landing_error_mm": landing,
        "wall_time_s": row["wall_time_s"],
    }


def run_trials(
    study: Any,
    config: Config,
    *,
    trials: int,
    jobs: int,
    allow_dirs: Sequence[str] = (),
    progress: Callable[[float, str], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> dict:
    """Add ``trials`` trials to ``study``, their runs on Ray (connected already). Trials run
    side by side while ``jobs`` leaves room for all of one trial's runs."""
    optuna = _optuna()
    TrialState = optuna.trial.TrialState
    base = config.base
    ranges = config.ranges
    dists = {r.key: r.distribution() for r in ranges}
    conditions = config.condition_objects()
    objectives = config.objective_objects()
    single = len(objectives) == 1
    per_trial = len(config.seeds) * len(conditions)
    sched = Scheduler(jobs=jobs, allow_dirs=allow_dirs)
    active: dict[int, _TrialRun] = {}
    counts = {"complete": 0, "pruned": 0, "failed": 0}
    numbers: list[int] = []
    asked = 0
    t0 = time.perf_counter()

    def finish(tr: _TrialRun, state: Any, values: Any = None, why: str = "") -> None:
        sched.cancel([j for j in tr.jobs if not j.done])
        active.pop(tr.trial.number, None)
        tr.trial.set_user_attr("wall_time_s", round(time.perf_counter() - tr.started, 3))
        if why:
            tr.trial.set_user_attr("error", why[:2000])
        study.tell(tr.trial, values, state=state)
        key = {TrialState.COMPLETE: "complete", TrialState.PRUNED: "pruned"}.get(state, "failed")
        counts[key] += 1

    try:
        while asked < trials or active:
            if stop is not None and stop():
                raise KeyboardInterrupt
            while asked < trials and (not active or sched.free >= per_trial):
                trial = study.ask(dists)
                asked += 1
                numbers.append(trial.number)
                tr = _TrialRun(trial, [], started=time.perf_counter())
                try:
                    tree = evaluate.tree_text(trial_tree(base, trial.params))
                except ParamError as e:
                    active[trial.number] = tr
                    finish(tr, TrialState.FAIL, why=f"{e.key}: {e.message}")
                    continue
                for cond in conditions:
                    for seed in config.seeds:
                        spec = RunSpec(
                            tree, seed, cond, config.duration, chunk_s=config.report_every
                        )
                        tr.jobs.append(sched.submit((trial.number, seed, cond.name), spec))
                active[trial.number] = tr
            sched.poll()
            for tr in list(active.values()):
                failed = [j for j in tr.jobs if j.error]
                if failed:
                    finish(tr, TrialState.FAIL, why=failed[0].error or "")
                    continue
                if all(j.done for j in tr.jobs):
                    rows = [evaluate.run_row(j.latest) for j in tr.jobs]
                    values = [o.value(rows) for o in objectives]
                    overall = evaluate.aggregate(rows)
                    tr.trial.set_user_attr("success_rate", overall["success_rate"])
                    tr.trial.set_user_attr("hits_mean", overall["hits"]["mean"])
                    tr.trial.set_user_attr("runs", [_compact(r) for r in rows])
                    finish(tr, TrialState.COMPLETE, values)
                    continue
                if not single:
                    continue
                steps = min(len(j.summaries) for j in tr.jobs)
                while tr.reported < steps:
                    rows = [j.summaries[tr.reported] for j in tr.jobs]
                    if all(r["progress"] >= 1.0 for r in rows):
                        break  # the last step is the trial's value itself
                    tr.trial.report(objectives[0].value(rows), tr.reported)
                    tr.reported += 1
                    if tr.trial.should_prune():
                        t_sim = max(r["sim_time_s"] for r in rows)
                        tr.trial.set_user_attr("pruned_at_s", t_sim)
                        finish(tr, TrialState.PRUNED)
                        break
            if progress is not None:
                partial = sum(
                    sum((1.0 if j.done else (j.latest or {}).get("progress", 0.0)) for j in tr.jobs)
                    / max(len(tr.jobs), 1)
                    for tr in active.values()
                )
                done = sum(counts.values())
                progress((done + partial) / max(trials, 1), _progress_text(study, counts, trials))
    except BaseException:
        for tr in list(active.values()):  # leave no trial RUNNING in the storage
            finish(tr, TrialState.FAIL, why="interrupted")
        raise
    return {
        "trials": numbers,
        **counts,
        "wall_time_s": round(time.perf_counter() - t0, 3),
    }


def _progress_text(study: Any, counts: dict, trials: int) -> str:
    done = sum(counts.values())
    text = f"trials {done}/{trials} ({counts['pruned']} pruned, {counts['failed']} failed)"
    if len(study.directions) == 1 and counts["complete"]:
        try:
            text += f" best {study.best_value:.4g}"
        except ValueError:
            pass
    return text


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------


def best_trial(study: Any) -> Any:
    """The best complete trial: the single objective's best, or among the Pareto front the
    best in the first objective (then the second, ...)."""
    optuna = _optuna()
    front = study.best_trials
    if not front:
        raise ParamError("--save-best", f"study {study.study_name!r} has no complete trial yet")
    signs = [1.0 if d == optuna.study.StudyDirection.MAXIMIZE else -1.0 for d in study.directions]
    return max(front, key=lambda t: tuple(s * v for s, v in zip(signs, t.values, strict=True)))


def trial_preset(study: Any, config: Config, trial: Any) -> Params:
    """The trial's tree as a preset, its ``meta`` saying where it came from."""
    tree = trial_tree(config.base, trial.params)
    values = tuple(float(v) for v in (trial.values or ()))
    meta = PresetMeta(
        study=study.study_name,
        trial=trial.number,
        objectives=values,
        objective_names=tuple(config.objectives) if values else (),
        date=_now(),
        conditions=tree.meta.conditions,
    )
    data = json.loads(to_json(tree))
    data["meta"] = json.loads(to_json(meta))
    return loads(json.dumps(data), source=f"trial {trial.number}")


def save_trial(
    study: Any, config: Config, trial: Any, name: str, directory: Path | None = None
) -> Path:
    """Write the trial as ``presets/NAME.json``. An existing preset is replaced only if the
    same study wrote it (a resumed study saving its new best)."""
    directory = presets.PRESET_DIR if directory is None else directory
    presets.check_name(name)
    target = directory / f"{name}.json"
    overwrite = False
    if target.exists():
        try:
            overwrite = presets.load_named(name, directory).meta.study == study.study_name
        except ParamError:
            overwrite = False
        if not overwrite:
            raise ParamError(
                "--save-best",
                f"preset {name!r} exists and was not written by study {study.study_name!r}; "
                "choose another name",
            )
    return presets.save(
        trial_preset(study, config, trial), name, overwrite=overwrite, directory=directory
    )


def trial_row(trial: Any) -> dict:
    return {
        "number": trial.number,
        "state": trial.state.name,
        "values": list(trial.values) if trial.values else None,
        "params": trial.params,
        "success_rate": trial.user_attrs.get("success_rate"),
        "hits_mean": trial.user_attrs.get("hits_mean"),
        "pruned_at_s": trial.user_attrs.get("pruned_at_s"),
        "error": trial.user_attrs.get("error"),
    }


def pareto(study: Any) -> list[int]:
    return [t.number for t in study.best_trials]


# ----------------------------------------------------------------------------------------------
# The command
# ----------------------------------------------------------------------------------------------


def add_tune_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", required=True, help="study NAME (resumed if it exists)")
    p.add_argument(
        "--storage",
        help="Optuna storage: any SQLAlchemy URL (default sqlite:///studies/NAME.db)",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="KEY[=LO:HI[:log]]",
        help="a key to search (repeatable; default: controller gains and weights, planner "
        "timing); its range from the tree unless given",
    )
    p.add_argument(
        "--objective",
        action="append",
        choices=tuple(evaluate.OBJECTIVES),
        help="what to optimise (repeatable; several: a Pareto front); default max_consecutive_hits",
    )
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS, help="trials to add (≥ 1)")
    p.add_argument(
        "--sampler",
        choices=("auto", "tpe", "nsga2"),
        help="default: TPE for one objective, NSGA-II for several",
    )
    p.add_argument(
        "--report-every",
        type=float,
        help="simulated seconds between a trial's reports for pruning (default duration/4)",
    )
    p.add_argument("--save-best", metavar="PRESET", help="write the best trial as a preset")


def run_study_cli(args: argparse.Namespace, tree: Callable[[], Params] | None) -> dict:
    """``juggle tune``: open or create the study, add the trials, report (and save)."""
    check_study_name(args.study)
    if args.trials < 1:
        raise ParamError("--trials", "at least 1")
    storage = args.storage or default_storage(args.study)
    seeds = (
        args.seed_list
        if args.seed_list is not None
        else (list(range(args.seeds)) if args.seeds is not None else None)
    )
    wanted = {
        "preset": args.preset,
        "tree": to_json(tree()) if tree is not None else None,
        "params": [parse_param(p).spec() for p in args.param] if args.param else None,
        "objectives": args.objective,
        "conditions": args.condition,
        "seeds": seeds,
        "duration": args.duration,
        "report_every": args.report_every,
        "sampler": args.sampler if args.sampler != "auto" else None,
    }
    study, config, created = open_study(args.study, storage, {**wanted, "trials": args.trials})
    cluster = connect(address=args.address, jobs=args.jobs)
    jobs = args.jobs or max(1, int(cluster["cpus"]))
    bar = Bar(f"tune {args.study}", enabled=not args.quiet)
    result = run_trials(
        study,
        config,
        trials=args.trials,
        jobs=jobs,
        allow_dirs=args.allow_dir or (),
        progress=bar,
    )
    counts = {k: result[k] for k in ("complete", "pruned", "failed")}
    bar(1.0, _progress_text(study, counts, args.trials))
    trials = study.get_trials(deepcopy=False)
    out: dict[str, Any] = {
        "study": args.study,
        "storage": storage,
        "created": created,
        "config": {k: v for k, v in config.to_json().items() if k != "tree"},
        "ray": {**cluster, "jobs": jobs},
        "this_call": result,
        "n_trials": len(trials),
        "states": {
            s: sum(t.state.name == s for t in trials)
            for s in ("COMPLETE", "PRUNED", "FAIL", "RUNNING", "WAITING")
        },
    }
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    if complete:
        best = best_trial(study)
        out["best"] = trial_row(best)
        baseline = [t for t in complete if t.user_attrs.get("baseline")]
        if baseline:
            out["baseline"] = trial_row(baseline[0])
        if len(config.objectives) > 1:
            out["pareto"] = [trial_row(t) for t in study.best_trials]
        if args.save_best:
            out["saved"] = str(save_trial(study, config, best, args.save_best))
    elif args.save_best:
        raise ParamError("--save-best", f"study {args.study!r} has no complete trial yet")
    return out
