"""One typed parameter tree: presets, --set keys and validation all come from it."""

import json
import math

import pytest

from engine import presets
from engine.params import (
    ParamError,
    Params,
    field_meta,
    from_dict,
    leaves,
    loads,
    parse_assignment,
    to_dict,
    to_json,
    with_value,
)
from tests.cli import juggle


def test_every_leaf_has_documentation_and_numbers_have_ranges():
    for leaf in leaves(Params()):
        assert leaf.meta.doc, f"{leaf.key} has no documentation"
        if isinstance(leaf.value, (int, float)) and not isinstance(leaf.value, bool):
            assert leaf.meta.lo is not None and leaf.meta.hi is not None, leaf.key
            assert leaf.meta.lo <= leaf.value <= leaf.meta.hi, leaf.key


def test_json_round_trip_is_exact():
    p = Params()
    assert loads(to_json(p)) == p
    assert from_dict(Params, json.loads(json.dumps(to_dict(p)))) == p


@pytest.mark.parametrize("name", ["one_ball", "two_balls", "three_ball_cascade"])
def test_shipped_presets_load(name):
    p = presets.load(name)
    assert isinstance(p, Params)
    assert p.balls.count == {"one_ball": 1, "two_balls": 2, "three_ball_cascade": 3}[name]


def test_set_reaches_every_leaf():
    """Every dotted key of the tree can be set to a valid value and read back."""
    tree = Params()
    for leaf in leaves(tree):
        value = leaf.value
        meta = leaf.meta
        if isinstance(value, bool):
            new = not value
        elif isinstance(value, int):
            new = int(meta.hi) if value != meta.hi else int(meta.lo)
        elif isinstance(value, float):
            new = (value + meta.hi) / 2 if value != meta.hi else (value + meta.lo) / 2
        elif isinstance(value, str):
            if meta.choices:
                new = next((c for c in meta.choices if c != value), value)
            else:
                continue  # free text (file and link names) is checked when the world loads
        else:  # a vector
            new = [min(max(x + 0.01, meta.lo), meta.hi) for x in value]
        try:
            changed = with_value(tree, leaf.key, new)
        except ParamError:
            # a cross-field check (a racket limit above the robot's, say): the other way
            if isinstance(value, float):
                new = (value + meta.lo) / 2
            changed = with_value(tree, leaf.key, new)
        got = changed
        for part in leaf.key.split("."):
            got = got[int(part)] if part.isdigit() else getattr(got, part)
        assert (list(got) if isinstance(got, tuple) else got) == new, leaf.key


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("controller.k1", -1.0, "below the minimum"),
        ("controller.k1", math.nan, "finite"),
        ("controller.k1", "fast", "expected a number"),
        ("vision.rate_hz", 1e9, "above the maximum"),
        ("planner.normal_law", "guess", "not one of"),
        ("balls.count", 2.5, "integer"),
        ("planner.left.0.position", [0.1, 0.2], "expected 3 values"),
        ("planner.left.0.normal", [0.0, 0.0, 0.0], "zero vector"),
        ("controller.nope", 1, "no such key"),
    ],
)
def test_bad_values_are_refused_with_the_key_named(key, value, words):
    with pytest.raises(ParamError) as e:
        with_value(Params(), key, value)
    assert key.split(".")[0] in str(e.value)
    assert words in str(e.value)


def test_unknown_key_in_a_preset_is_named():
    with pytest.raises(ParamError, match=r"controller\.kk1: unknown key"):
        from_dict(Params, {"controller": {"kk1": 3}})


def test_parse_assignment():
    assert parse_assignment("controller.k1=12.5") == ("controller.k1", 12.5)
    assert parse_assignment("planner.normal_law=eq4") == ("planner.normal_law", "eq4")
    assert parse_assignment("planner.left.0.position=[0.5,0.2,0.4]") == (
        "planner.left.0.position",
        [0.5, 0.2, 0.4],
    )


def test_reset_only_keys_are_marked():
    assert field_meta("world.dt_s").reset
    assert field_meta("robot.left.urdf").reset
    assert not field_meta("controller.k1").reset
    assert not field_meta("planner.left.1.position").reset


def test_cli_presets_list_and_show():
    out = juggle("presets", "list").stdout.split()
    assert {"one_ball", "two_balls", "three_ball_cascade"} <= set(out)
    shown = juggle("presets", "show", "one_ball").stdout
    assert loads(shown) == presets.load("one_ball")
    assert set(json.loads(shown)) == set(to_dict(Params()))  # the full tree


def test_cli_validate_names_the_bad_key(tmp_path):
    good = tmp_path / "good.json"
    good.write_text(to_json(Params()))
    assert juggle("presets", "validate", str(good)).returncode == 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"observer": {"gate": 0.2}}))
    r = juggle("presets", "validate", str(bad), check=False)
    assert r.returncode != 0
    assert "observer.gate" in r.stderr and "below the minimum" in r.stderr
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json")
    r = juggle("presets", "validate", str(broken), check=False)
    assert r.returncode != 0 and "not valid JSON" in r.stderr
    wrong_link = tmp_path / "wrong_link.json"
    wrong_link.write_text(json.dumps({"robot": {"left": {"tip_link": "nowhere"}}}))
    r = juggle("presets", "validate", str(wrong_link), check=False)
    assert r.returncode != 0 and "robot.left.tip_link" in r.stderr


def test_preset_save_is_atomic_and_never_overwrites_silently(tmp_path):
    p = with_value(Params(), "controller.k1", 33.0)
    path = presets.save(p, "mine", directory=tmp_path)
    assert presets.load(str(path)) == p
    with pytest.raises(FileExistsError):
        presets.save(Params(), "mine", directory=tmp_path)
    assert presets.load(str(path)) == p  # untouched
    presets.save(Params(), "mine", overwrite=True, directory=tmp_path)
    assert presets.load(str(path)) == Params()
    assert not list(tmp_path.glob(".tmp*"))
    for bad in ("../escape", "a/b", "", ".hidden", "x" * 65, "spaces here"):
        with pytest.raises(ParamError):
            presets.save(p, bad, directory=tmp_path)
