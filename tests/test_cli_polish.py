"""The command line reads well: defaults in --help, a summary with units, presets with their
descriptions, every bad key at once, and a replay file opened by ``juggle replay``."""

from __future__ import annotations

import json
import re

from engine import presets
from engine.cli import format_summary
from engine.params import to_json
from tests.cli import juggle


def test_help_shows_the_defaults_and_explains_host_and_port():
    run = juggle("run", "--help").stdout
    assert "(default: three_ball_cascade)" in run and "(default: 60.0)" in run
    assert "(default: None)" not in run and "(default: False)" not in run
    serve = juggle("serve", "--help").stdout
    assert "address to listen on" in serve and "(default: 127.0.0.1)" in serve
    assert "TCP port of the dashboard (default: 8080)" in serve
    assert "replay" in juggle("--help").stdout


def test_the_summary_has_units_and_no_python_dicts_or_none():
    summary = json.loads(
        juggle("run", "--preset", "one_ball", "--duration", "1.5", "--json", "--quiet").stdout
    )
    lines = format_summary(summary)
    text = "\n".join(lines)
    assert "{" not in text and "None" not in text and "[" not in text.split("robot warnings")[0]
    assert re.search(r"^hits\s+\d+ \(left \d+, right \d+\)$", text, re.M)
    assert re.search(r"^QP solve\s+median [\d.]+ µs, p99 [\d.]+ µs$", text, re.M)
    assert re.search(r"^impact error\s+median [\d.]+ mm", text, re.M)
    starts = {re.match(r"^.*?\S\s{2,}", line).end() for line in lines}
    assert len(starts) == 1  # the values in one column
    printed = juggle("run", "--preset", "one_ball", "--duration", "0.2", "--quiet").stdout
    assert "simulated" in printed and "{" not in printed


def test_presets_list_gives_each_ones_description():
    out = juggle("presets", "list").stdout.splitlines()
    names = presets.list_presets()
    assert len(out) == len(names)
    for line, name in zip(out, names, strict=True):
        assert line.startswith(name)
        assert line[len(name) :].strip() == presets.description(name)
        assert presets.description(name)  # the shipped ones all have one


def test_presets_validate_names_every_bad_key(tmp_path):
    data = json.loads(to_json(presets.load("one_ball")))
    data["controller"]["k1"] = 1e9
    data["controller"]["w1"] = "x"
    data["planner"]["alpha"] = 7
    data["nope"] = 1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    r = juggle("presets", "validate", str(path), check=False)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "4 bad entries" in r.stderr
    for key in ("controller.k1", "controller.w1", "planner.alpha", "nope"):
        assert f"  {key}:" in r.stderr


def test_replay_refuses_a_file_that_is_not_one(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"nothing")
    r = juggle("replay", str(bad), "--port", "1", check=False)
    assert r.returncode == 2 and "not a replay file" in r.stderr and "Traceback" not in r.stderr
    missing = juggle("replay", str(tmp_path / "none.npz"), check=False)
    assert missing.returncode == 2 and "cannot read" in missing.stderr
