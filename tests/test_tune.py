"""juggle eval and juggle tune on a real (local, 2-CPU) Ray, a real Optuna study in SQLite,
and one real Ray head started with ``ray start --head``. Runs are a few simulated seconds."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from engine import cli, presets, tune
from engine.params import to_json
from tests import ray_session
from tests.cli import ROOT, juggle
from tests.conftest_web import free_port

local_ray = ray_session.local_ray  # the session's Ray (a fixture)

COMPARED = ("hits", "drops", "max_consecutive_hits", "landing_error_mm", "impact_error_mm")


def _main(capsys, *args: str) -> dict:
    assert cli.main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_has_the_numbers_of_juggle_run_for_each_seed_and_condition(local_ray, capsys):
    out = _main(
        capsys,
        *("eval", "--seeds", "2", "--duration", "1.5", "--jobs", "2", "--json", "--quiet"),
        *("--condition", "nominal", "--condition", "noisy+alpha_off"),
    )
    assert len(out["runs"]) == 4
    assert [(r["seed"], r["condition"]) for r in out["runs"]] == [
        (0, "nominal"),
        (1, "nominal"),
        (0, "noisy+alpha_off"),
        (1, "noisy+alpha_off"),
    ]
    assert {r["worker"]["node"] for r in out["runs"]} <= set(out["ray"]["nodes"])
    for r in out["runs"]:
        sets = [a for s in r["set"] for a in ("--set", s)]
        args = ["--seed", str(r["seed"]), "--duration", "1.5", "--json", "--quiet"]
        alone = json.loads(juggle("run", *args, *sets).stdout)
        for key in COMPARED:
            assert r[key] == alone[key], (r["seed"], r["condition"], key)
    assert len(out["runs"][2]["set"]) == 4  # σ, latency, dropout and the drawn α
    overall = out["overall"]
    drops = [r["drops"] for r in out["runs"]]
    assert overall["success_rate"] == sum(d == 0 for d in drops) / 4
    assert set(overall["by_condition"]) == {"nominal", "noisy+alpha_off"}
    assert overall["wall_time_s"] > 0 and overall["runs_wall_time_s"] > 0


def _tune_args(storage: str, *extra: str) -> list[str]:
    return [
        *("tune", "--study", "tiny", "--storage", storage, "--trials", "3"),
        *("--seeds", "2", "--duration", "1.5", "--jobs", "2", "--json", "--quiet"),
        *("--param", "controller.k1=20:60", "--param", "planner.swing_time_s"),
        *extra,
    ]


def test_a_tiny_study_resumes_and_saves_a_preset_that_validates(
    local_ray, capsys, tmp_path, monkeypatch
):
    monkeypatch.setattr(presets, "PRESET_DIR", tmp_path)
    storage = f"sqlite:///{tmp_path / 'tiny.db'}"
    first = _main(capsys, *_tune_args(storage, "--save-best", "tuned_tiny"))
    assert first["created"] and first["n_trials"] == 3
    assert first["baseline"]["number"] == 0  # the preset itself, enqueued
    assert first["baseline"]["params"] == {"controller.k1": 40.0, "planner.swing_time_s": 0.06}
    saved = Path(first["saved"])
    assert saved == tmp_path / "tuned_tiny.json"
    # the same command again adds three trials to the same study and replaces its own preset
    again = _main(capsys, *_tune_args(storage, "--save-best", "tuned_tiny"))
    assert not again["created"] and again["n_trials"] == 6
    assert again["this_call"]["trials"] == [3, 4, 5]
    preset = presets.load(str(saved))
    best = again["best"]
    assert preset.meta.study == "tiny" and preset.meta.trial == best["number"]
    assert list(preset.meta.objectives) == best["values"]
    assert preset.meta.objective_names == ("max_consecutive_hits",) and preset.meta.date
    assert preset.controller.k1 == best["params"]["controller.k1"]
    r = juggle("presets", "validate", str(saved))
    assert "valid" in r.stdout
    # a contradicting option is refused, naming it
    capsys.readouterr()
    bad = _tune_args(storage)
    bad[bad.index("--seeds") + 1] = "3"
    assert cli.main(bad) == 2
    assert "--seeds" in capsys.readouterr().err


def test_a_trial_that_drops_every_ball_is_pruned_before_its_end(local_ray, tmp_path):
    storage = f"sqlite:///{tmp_path / 'prune.db'}"
    base = presets.load("three_ball_cascade")
    study, config, created = tune.open_study(
        "prune",
        storage,
        {
            "preset": "three_ball_cascade",
            "tree": to_json(base),
            "params": ["world.drop_height_m=0.1:1.5"],
            "seeds": [0, 1],
            "duration": 2.0,
            "report_every": 0.5,
        },
    )
    assert created
    study.enqueue_trial({"world.drop_height_m": 0.12})
    study.enqueue_trial({"world.drop_height_m": 1.4})  # above the rackets: every ball drops
    result = tune.run_trials(study, config, trials=3, jobs=2)
    assert result["complete"] == 2 and result["pruned"] == 1
    pruned = study.trials[2]
    assert pruned.state.name == "PRUNED"
    assert pruned.user_attrs["pruned_at_s"] < 2.0
    assert study.trials[0].values[0] > 0


def _ray_processes(marker: str) -> list[int]:
    """Processes whose command line names ``marker`` (this test's own Ray temp dir), and
    their descendants (the head's agents and workers)."""
    found, parent = set(), {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        pid = int(entry.name)
        parent[pid] = int(stat.rsplit(")", 1)[1].split()[1])
        if marker in cmdline and pid != os.getpid():
            found.add(pid)
    grew = True
    while grew:
        more = {pid for pid, ppid in parent.items() if ppid in found} - found
        found |= more
        grew = bool(more)
    return sorted(found)


@pytest.fixture
def ray_head():
    """A Ray head started with ``ray start --head --port P`` (its own temp dir); stopped by
    the ids of its own processes (``ray stop`` would end every Ray on this machine, the
    test session's and anyone else's)."""
    port = free_port()
    temp = f"/tmp/rt{port}"
    ray_cli = str(Path(sys.executable).parent / "ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    start = [ray_cli, "start", "--head", "--port", str(port), "--num-cpus", "2"]
    start += ["--temp-dir", temp, "--include-dashboard=false", "--disable-usage-stats"]
    subprocess.run(start, check=True, capture_output=True, text=True, timeout=120, env=env)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        pids = _ray_processes(temp)
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + 5
        while _ray_processes(temp) and time.monotonic() < deadline:
            time.sleep(0.2)
        for pid in _ray_processes(temp):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def test_eval_runs_its_tasks_on_a_ray_cluster_given_by_address(ray_head):
    r = subprocess.run(
        [
            *(sys.executable, "-m", "engine.cli", "eval", "--address", ray_head),
            *("--preset", "one_ball", "--seeds", "2", "--duration", "1", "--json", "--quiet"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    port = ray_head.rsplit(":", 1)[1]
    assert out["ray"]["address"].endswith(f":{port}")
    assert out["ray"]["cpus"] == 2.0
    assert len(out["runs"]) == 2
    assert {run["worker"]["node"] for run in out["runs"]} <= set(out["ray"]["nodes"])
    assert all(run["worker"]["pid"] not in (os.getpid(),) for run in out["runs"])
