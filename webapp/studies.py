"""The Studies tab: watch a tuning study (``juggle tune``) as its trials arrive, load or save
any trial, and evaluate the current tuning on Ray workers.

Only normal viser controls (dropdowns, buttons, number inputs, a text input), so the guard
checks everything a client sends here like any other control. Callbacks only record what was
asked: a poller thread reads the selected study from its storage every ``POLL_S`` and redraws
the table, the objective by trial, the Pareto front and the parameter importances (Optuna's
default evaluator) when something changed; loading and saving go through the dashboard's edit
worker (:class:`webapp.edits.Edits`), a load through the runner's ``set_params`` and a reset
like a preset's; an evaluation runs in its own thread, its runs on a local Ray (started in
this process, ``EVAL_CPUS`` CPUs so that one core stays with the live engine, its workers
at niceness ``EVAL_NICENESS``) or the one this process is connected to already.
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from engine import distributed, evaluate, presets, tune
from engine.runner import Runner

from .edits import Edits, Report

POLL_S = 2.0
"""how often the selected study is read from its storage [s]"""
MAX_ROWS = 40
"""trials shown in the table (the latest)"""
NONE = "(none)"
EVAL_CONDITIONS = ("nominal", "noisy", "alpha_off", "drag", "launch_spread", "noisy+alpha_off")
EVAL_CPUS = max(1, (os.cpu_count() or 2) - 1)
"""CPUs of the local Ray the dashboard starts for evaluations"""
EVAL_NICENESS = 15
"""the dashboard's local Ray runs its workers at this niceness (Ray's default): the live
engine keeps its core first"""


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _md(text: str) -> str:
    from .app import md_escape

    return md_escape(text)


def _axes(x: str, y: str) -> tuple[uplot.Axis, uplot.Axis]:
    """Labelled axes (a trial number or an objective has no unit of its own)."""
    return (uplot.Axis(label=x, labelSize=14, size=30), uplot.Axis(label=y, labelSize=14, size=44))


class StudiesTab:
    """Build inside the tab's container; :meth:`stop` ends the poller."""

    def __init__(
        self,
        server: viser.ViserServer,
        runner: Runner,
        edits: Edits,
        report: Report,
        *,
        preset_dir: Path,
        studies_dir: Path | None = None,
        preset_list: Any = None,
    ) -> None:
        self.server, self.runner, self.edits, self.report = server, runner, edits, report
        self.preset_dir = Path(preset_dir)
        self.studies_dir = tune.STUDY_DIR if studies_dir is None else Path(studies_dir)
        self.preset_list = preset_list
        """the Presets tab's dropdown: it lists a preset saved here too"""
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._storages: dict[str, tuple[str, str]] = {}
        """dropdown label → (study name, storage URL)"""
        self._selected = NONE
        self._signature: Any = None
        self._trials: dict[str, int] = {}
        """trial dropdown label → trial number"""
        self._eval_busy = threading.Lock()
        self.last_eval: dict | None = None
        """the last evaluation's result (tests)"""
        gui = server.gui
        self.study_list = gui.add_dropdown(
            "watched study", (NONE,), hint="studies in studies/*.db (juggle tune --study NAME)"
        )
        refresh = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
        self.summary = gui.add_markdown("")
        self.trial_list = gui.add_dropdown("chosen trial", (NONE,), hint="a trial of the study")
        load = gui.add_button(
            "Load trial", icon=viser.Icon.FOLDER_OPEN, hint="into the live engine, and reset"
        )
        self.save_name = gui.add_text(
            "save trial as", "tuned", hint="NAME → presets/NAME.json, with the trial in its meta"
        )
        save = gui.add_button("Save trial as preset", icon=viser.Icon.DEVICE_FLOPPY)
        with gui.add_folder("Objective by trial"):
            self.objective_plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    uplot.Series(label="trial"),
                    uplot.Series(
                        label="value",
                        stroke="#3373e6",
                        width=0,
                        points=uplot.Series_Points(show=True, size=6),
                    ),
                    uplot.Series(label="best so far", stroke="#e65c33", width=1.5),
                ),
                scales={"x": uplot.Scale(time=False), "y": uplot.Scale(auto=True)},
                axes=_axes("trial", "objective"),
                legend=uplot.Legend(show=True),
                title="Objective by trial",
                padding=(14, 8, 0, 0),
                aspect=1.6,
            )
        with gui.add_folder("Pareto front", expand_by_default=False):
            self.pareto_plot = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    uplot.Series(label="objective 1"),
                    uplot.Series(
                        label="trials",
                        stroke="#888888",
                        width=0,
                        points=uplot.Series_Points(show=True, size=5),
                    ),
                    uplot.Series(
                        label="Pareto front",
                        stroke="#e65c33",
                        width=1.5,
                        spanGaps=True,
                        points=uplot.Series_Points(show=True, size=7),
                    ),
                ),
                scales={"x": uplot.Scale(time=False), "y": uplot.Scale(auto=True)},
                axes=_axes("objective 1", "objective 2"),
                legend=uplot.Legend(show=True),
                title="Pareto front",
                padding=(14, 8, 0, 0),
                aspect=1.6,
            )
            self.pareto_text = gui.add_markdown("")
        with gui.add_folder("Parameter importances", expand_by_default=False):
            self.importances = gui.add_markdown("")
        with gui.add_folder("Trials"):
            self.table = gui.add_markdown("")
        with gui.add_folder("Evaluate the current tuning"):
            self.eval_seeds = gui.add_number("eval seeds", 4, min=1, max=32, step=1)
            self.eval_duration = gui.add_number(
                "eval duration", 10.0, min=1.0, max=120.0, step=1.0, hint="simulated s per run"
            )
            self.eval_condition = gui.add_dropdown(
                "eval condition", EVAL_CONDITIONS, initial_value="nominal"
            )
            run_eval = gui.add_button(
                "Evaluate",
                icon=viser.Icon.PLAYER_PLAY,
                hint="runs juggle eval of the live tuning on Ray workers (the engine keeps "
                "running)",
            )
            self.eval_status = gui.add_markdown("")
            self.eval_table = gui.add_markdown("")

        @refresh.on_click
        def _(_: Any) -> None:
            self._wake.set()

        @self.study_list.on_update
        def _(event: Any) -> None:
            if event.client is None:
                return
            with self._lock:
                self._selected = self.study_list.value
                self._signature = None
            self._wake.set()

        @load.on_click
        def _(event: Any) -> None:
            study, number = self._chosen()
            if study is None:
                report(event.client, "choose a study and a trial first", True)
                return
            edits.call(lambda: self._load(study, number), client=event.client)

        @save.on_click
        def _(event: Any) -> None:
            study, number = self._chosen()
            name = self.save_name.value.strip()
            if study is None:
                report(event.client, "choose a study and a trial first", True)
                return
            edits.call(lambda: self._save(study, number, name), client=event.client)

        @run_eval.on_click
        def _(event: Any) -> None:
            request = (
                int(self.eval_seeds.value),
                float(self.eval_duration.value),
                str(self.eval_condition.value),
            )
            self._start_eval(event.client, *request)

        self._thread = threading.Thread(target=self._poll_loop, name="studies", daemon=True)
        self._thread.start()

    # -- requests --------------------------------------------------------------------------

    def _chosen(self) -> tuple[tuple[str, str] | None, int]:
        with self._lock:
            study = self._storages.get(self.study_list.value)
            number = self._trials.get(self.trial_list.value)
        if study is None or number is None:
            return None, -1
        return study, number

    def _open(self, study: tuple[str, str]) -> tuple[Any, tune.Config]:
        return tune.load_study(*study)

    def _load(self, study: tuple[str, str], number: int) -> str:
        """In the edit worker: the trial's tree into the runner (validated), then a reset."""
        s, config = self._open(study)
        trial = next(t for t in s.trials if t.number == number)
        self.runner.set_params(tune.trial_preset(s, config, trial))
        self.runner.reset()
        return f"study {study[0]}, trial {number}: loaded and reset"

    def _save(self, study: tuple[str, str], number: int, name: str) -> str:
        s, config = self._open(study)
        presets.check_name(name)
        tree = tune.trial_preset(s, config, next(t for t in s.trials if t.number == number))
        presets.save(tree, name, overwrite=False, directory=self.preset_dir)
        if self.preset_list is not None:
            self.preset_list.options = presets.list_presets(self.preset_dir)
        return f"study {study[0]}, trial {number}: saved {self.preset_dir.name}/{name}.json"

    # -- evaluating the live tuning ----------------------------------------------------------

    def _start_eval(self, client: Any, seeds: int, duration: float, condition: str) -> None:
        if not self._eval_busy.acquire(blocking=False):
            self.report(client, "an evaluation is running already", False)
            return
        params = self.runner.params

        def work() -> None:
            try:
                self.eval_status.content = "starting Ray workers …"
                cluster = distributed.connect(jobs=EVAL_CPUS, niceness=EVAL_NICENESS)
                jobs = max(1, int(cluster["cpus"]))
                cond = evaluate.resolve(condition, params)
                tree = evaluate.tree_text(params)
                specs = [
                    distributed.RunSpec(tree, k, cond, duration, chunk_s=min(duration, 2.0))
                    for k in range(seeds)
                ]

                def progress(fraction: float, text: str) -> None:
                    self.eval_status.content = f"evaluating: {fraction * 100:.0f} % ({text})"

                result = distributed.evaluate(specs, jobs=jobs, progress=progress)
                self.last_eval = result
                self._show_eval(result, condition, duration)
                self.report(client, f"evaluation done: {len(specs)} runs", False)
            except Exception as e:  # say it; the thread ends either way
                self.eval_status.content = f"**evaluation failed:** {_md(str(e))}"
                self.report(client, f"evaluation failed: {type(e).__name__}: {e}", True)
            finally:
                self._eval_busy.release()

        threading.Thread(target=work, name="studies-eval", daemon=True).start()

    def _show_eval(self, result: dict, condition: str, duration: float) -> None:
        o = result["overall"]
        self.eval_status.content = (
            f"{o['runs']} runs × {duration:g} s, {_md(condition)}: success rate "
            f"**{o['success_rate']:.2f}**, hits median {_fmt(o['hits']['median'])} "
            f"(p10 {_fmt(o['hits']['p10'])}), wall {o['wall_time_s']:.0f} s"
        )
        rows = [
            "| seed | hits | drops | best run | landing mm | peak acc |",
            "|---|---|---|---|---|---|",
        ]
        for r in result["runs"]:
            acc = ((r.get("limits") or {}).get("acceleration") or {}).get("peak_ratio")
            rows.append(
                f"| {r['seed']} | {r['hits']} | {r['drops']} | {r['max_consecutive_hits']} | "
                f"{_fmt((r.get('landing_error_mm') or {}).get('median'))} | {_fmt(acc)} |"
            )
        self.eval_table.content = "\n".join(rows)

    # -- watching a study --------------------------------------------------------------------

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=5.0)

    def _poll_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._refresh()
            except Exception as e:  # keep watching; say what went wrong
                self.summary.content = f"**cannot read the study:** {_md(str(e))}"
            self._wake.wait(POLL_S)
            self._wake.clear()

    def _refresh(self) -> None:
        found = tune.list_studies(self.studies_dir)
        names = [n for n, _ in found]
        labels = {
            (n if names.count(n) == 1 else f"{n} @ {Path(url).name}"): (n, url) for n, url in found
        }
        with self._lock:
            self._storages = labels
            options = tuple(labels) or (NONE,)
            if tuple(self.study_list.options) != options:
                self.study_list.options = options
            if self._selected not in labels:
                self._selected = options[0]
                self._signature = None
                self.study_list.value = self._selected
            elif self.study_list.value not in labels:
                self.study_list.value = self._selected
            # (another listed value is a client's choice whose callback has not run yet: viser
            # stores it first, so overwriting it here would lose the choice)
            chosen = labels.get(self._selected)
        if chosen is None:
            self.summary.content = "No study yet: `juggle tune --study NAME` makes one."
            return
        study, config = tune.load_study(*chosen)
        trials = study.get_trials(deepcopy=False)
        signature = tuple((t.number, t.state.name, t.values and tuple(t.values)) for t in trials)
        if signature == self._signature:
            return
        self._signature = signature
        self._draw(study, config, trials)

    def _draw(self, study: Any, config: tune.Config, trials: list) -> None:
        complete = [t for t in trials if t.state.name == "COMPLETE"]
        states = {s: sum(t.state.name == s for t in trials) for s in ("COMPLETE", "PRUNED", "FAIL")}
        running = len(trials) - sum(states.values())
        self.summary.content = (
            f"**{_md(study.study_name)}**: {len(trials)} trials ({states['COMPLETE']} complete, "
            f"{states['PRUNED']} pruned, {states['FAIL']} failed, {running} running); objectives "
            f"{_md(', '.join(config.objectives))}; {len(config.seeds)} seeds × "
            f"{_md(', '.join(config.conditions))} × {config.duration:g} s; preset "
            f"{_md(config.preset)}"
        )
        labels = {}
        for t in trials:
            value = "" if not t.values else " " + "/".join(f"{v:.4g}" for v in t.values)
            labels[f"#{t.number} {t.state.name.lower()}{value}"] = t.number
        with self._lock:
            self._trials = labels
            options = tuple(labels) or (NONE,)
            if tuple(self.trial_list.options) != options:
                keep = self.trial_list.value
                self.trial_list.options = options
                if keep not in labels:
                    best = tune.best_trial(study).number if complete else None
                    pick = next((k for k, n in labels.items() if n == best), options[-1])
                    self.trial_list.value = pick
        self._draw_table(trials, config)
        self._draw_objective(study, complete)
        self._draw_pareto(study, complete, config)
        self._draw_importances(study, complete, config)

    def _draw_table(self, trials: list, config: tune.Config) -> None:
        keys = [r.key for r in config.ranges]
        head = ["#", "state", *config.objectives, "success", *[k.rsplit(".", 1)[-1] for k in keys]]
        rows = ["| " + " | ".join(_md(h) for h in head) + " |", "|" + "---|" * len(head)]
        for t in trials[-MAX_ROWS:]:
            values = list(t.values) if t.values else [None] * len(config.objectives)
            cells = [
                str(t.number),
                t.state.name.lower(),
                *(_fmt(v) for v in values),
                _fmt(t.user_attrs.get("success_rate")),
                *(_fmt(t.params.get(k)) for k in keys),
            ]
            rows.append("| " + " | ".join(cells) + " |")
        self.table.content = "\n".join(rows)

    def _draw_objective(self, study: Any, complete: list) -> None:
        if not complete:
            self.objective_plot.data = (np.zeros(1), np.zeros(1), np.zeros(1))
            return
        maximize = study.directions[0].name == "MAXIMIZE"
        x = np.array([t.number for t in complete], dtype=float)
        y = np.array([t.values[0] for t in complete], dtype=float)
        best = np.maximum.accumulate(y) if maximize else np.minimum.accumulate(y)
        self.objective_plot.data = (x, y, best)

    def _draw_pareto(self, study: Any, complete: list, config: tune.Config) -> None:
        if len(config.objectives) < 2 or not complete:
            self.pareto_text.content = "A Pareto front needs two objectives or more."
            return
        front = {t.number for t in study.best_trials}
        order = sorted(complete, key=lambda t: t.values[0])
        x = np.array([t.values[0] for t in order], dtype=float)
        y = np.array([t.values[1] for t in order], dtype=float)
        on = np.array([t.values[1] if t.number in front else math.nan for t in order], dtype=float)
        self.pareto_plot.data = (x, y, on)
        names = config.objectives
        rows = [
            "| trial | " + " | ".join(_md(n) for n in names) + " |",
            "|---|" + "---|" * len(names),
        ]
        for t in sorted((t for t in complete if t.number in front), key=lambda t: t.values[0]):
            rows.append(f"| {t.number} | " + " | ".join(_fmt(v) for v in t.values) + " |")
        self.pareto_text.content = f"x: {_md(names[0])}, y: {_md(names[1])}\n\n" + "\n".join(rows)

    def _draw_importances(self, study: Any, complete: list, config: tune.Config) -> None:
        import optuna

        if len(complete) < 3:
            self.importances.content = "Importances need three complete trials or more."
            return
        t0 = time.perf_counter()
        try:
            found = optuna.importance.get_param_importances(study, target=lambda t: t.values[0])
        except Exception as e:  # too few distinct values, ...
            self.importances.content = f"no importances yet ({_md(str(e))})"
            return
        rows = [
            f"of {_md(config.objectives[0])} (fANOVA, {len(complete)} trials)",
            "",
            "| key | importance |",
            "|---|---|",
        ]
        for key, value in found.items():
            bar = "█" * round(20 * value)
            rows.append(f"| {_md(key)} | {value:.3f} {bar} |")
        rows.append(f"\n({time.perf_counter() - t0:.1f} s)")
        self.importances.content = "\n".join(rows)
