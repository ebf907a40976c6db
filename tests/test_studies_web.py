"""The dashboard's Studies tab through a real viser server and a websocket client: a study
made by engine.tune (its trials told without simulating), a trial loaded into the live
engine and saved as a preset, and the current tuning evaluated on the session's Ray."""

from __future__ import annotations

import shutil

import pytest

from engine import presets, tune
from engine.params import to_json
from tests import ray_session
from tests.conftest_web import serving, wait_for

local_ray = ray_session.local_ray


@pytest.fixture
def study_dir(tmp_path, monkeypatch):
    """A study of two complete trials in a temporary studies/ (and a preset dir)."""
    studies = tmp_path / "studies"
    studies.mkdir()
    monkeypatch.setattr(tune, "STUDY_DIR", studies)
    base = presets.load("one_ball")
    study, config, _ = tune.open_study(
        "webstudy",
        tune.default_storage("webstudy", studies),
        {
            "preset": "one_ball",
            "tree": to_json(base),
            "params": ["controller.k1=10:60", "planner.swing_time_s=0.04:0.1"],
            "seeds": [0],
            "duration": 2.0,
        },
    )
    dists = {r.key: r.distribution() for r in config.ranges}
    first = study.ask(dists)  # the enqueued baseline
    study.tell(first, [5.0])
    study.enqueue_trial({"controller.k1": 33.0, "planner.swing_time_s": 0.07})
    second = study.ask(dists)
    second.set_user_attr("success_rate", 1.0)
    study.tell(second, [7.0])
    preset_dir = tmp_path / "presets"
    preset_dir.mkdir()
    shutil.copy(presets.PRESET_DIR / "one_ball.json", preset_dir / "one_ball.json")
    return preset_dir


def _option(g, prefix: str) -> str:
    return next(o for o in g.props["options"] if o.startswith(prefix))


def test_the_studies_tab_loads_and_saves_a_trial(study_dir):
    with serving("one_ball", preset_dir=study_dir) as served:
        client = served.client()
        try:
            study = client.one(label="watched study")
            wait_for(lambda: "webstudy" in client.value_of(study.uuid))
            trial = client.one(label="chosen trial")
            wait_for(lambda: any(o.startswith("#1 ") for o in trial.props["options"]))
            # the best trial (#1, 7 hits) is chosen first; pick the baseline and back
            client.set_value(trial.uuid, _option(trial, "#0 "))
            client.set_value(trial.uuid, _option(trial, "#1 "))
            wait_for(lambda: client.value_of(trial.uuid).startswith("#1 "))
            client.click(client.one(label="Load trial").uuid)
            runner = served.runner
            wait_for(lambda: runner.params.controller.k1 == 33.0)
            assert runner.params.planner.swing_time_s == 0.07
            assert runner.params.meta.study == "webstudy" and runner.params.meta.trial == 1
            table = client.find(label=None)
            assert any("0.07" in (g.props.get("_markdown") or "") for g in table)
            # save it as a preset: it validates and carries the trial in its meta
            client.set_value(client.one(label="save trial as").uuid, "from_trial")
            client.click(client.one(label="Save trial as preset").uuid)
            path = study_dir / "from_trial.json"
            wait_for(path.exists)
            saved = presets.load(str(path))
            assert saved.controller.k1 == 33.0 and saved.meta.objectives == (7.0,)
            preset_list = client.one(label="preset")
            wait_for(lambda: "from_trial" in preset_list.props["options"])
        finally:
            client.close()


def test_the_studies_tab_evaluates_the_live_tuning_on_ray(study_dir, local_ray):
    with serving("one_ball", preset_dir=study_dir) as served:
        client = served.client()
        try:
            client.set_value(client.one(label="eval seeds").uuid, 2)
            client.set_value(client.one(label="eval duration").uuid, 1.0)
            t0 = served.runner.status().sim_time
            client.click(client.one(label="Evaluate").uuid)
            tab = served.dashboard.studies
            wait_for(lambda: tab.last_eval is not None, timeout=120)
            assert [r["seed"] for r in tab.last_eval["runs"]] == [0, 1]
            assert served.runner.status().state == "running"  # never paused
            assert served.runner.status().sim_time > t0
            wait_for(lambda: "success rate" in (tab.eval_status.content or ""))
        finally:
            client.close()
