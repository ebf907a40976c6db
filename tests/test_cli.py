"""The command line refuses bad input with one line and exit code 2, never a traceback."""

import json

import pytest

from engine import presets
from engine.params import loads, to_json
from tests.cli import ROOT, juggle


def refused(r, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and r.stdout == ""
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1, r.stderr  # one line says what is wrong (after argparse's usage)
    for w in words:
        assert w in r.stderr, (w, r.stderr)


@pytest.mark.parametrize("value", ["nan", "inf", "-5", "0", "1e300", "soon"])
def test_a_bad_duration_is_refused(value):
    refused(juggle("run", "--duration", value, "--quiet", check=False), "duration")


def test_a_set_value_takes_effect():
    base = ["run", "--preset", "one_ball", "--duration", "3", "--seed", "1", "--json", "--quiet"]
    default = json.loads(juggle(*base).stdout)
    # the first ball dropped from g F²/8 above the racket, so it arrives as fast as a thrown one
    slow = juggle(
        *base, "--set", "planner.flight_time_s=0.8", "--set", "balls.launch_height_m=0.785"
    )
    slow = json.loads(slow.stdout)
    # the planner used the value, and the balls really flew that long
    assert default["flight_time_s"]["planned"] == 0.6
    assert slow["flight_time_s"]["planned"] == 0.8
    assert slow["flight_time_s"]["median"] == pytest.approx(0.8, abs=0.02)
    refused(juggle(*base, "--set", "controller.k1=1000", check=False), "controller.k1")


@pytest.mark.parametrize(
    ("assignment", "words"),
    [
        ("planner.left.-1.position=[0.5,0.2,0.4]", ["planner.left.-1", "not a list index"]),
        ("planner.left.7.position=[0.5,0.2,0.4]", ["no index 7"]),
        ("balls.count=2.5", ["balls.count", "integer"]),
        ("controller.joint_weights=[0.01,0.01]", ["joint_weights", "7 joints"]),
    ],
)
def test_a_bad_set_is_refused_with_its_key(assignment, words):
    r = juggle("run", "--duration", "0.01", "--quiet", "--set", assignment, check=False)
    refused(r, *words)


def test_deep_or_huge_json_gets_one_line(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    for args in (
        ["run", "--preset", str(deep), "--duration", "0.01"],
        ["presets", "show", str(deep)],
        ["presets", "validate", str(deep)],
        ["serve", "--preset", str(deep), "--port", "1"],
    ):
        refused(juggle(*args, check=False), "nests deeper")
    huge = tmp_path / "huge.json"
    data = json.loads(to_json(presets.load("one_ball")))
    data["controller"]["joint_weights"] = [0.01] * 4_000_000
    huge.write_text(json.dumps(data))
    refused(juggle("presets", "validate", str(huge), check=False), "bytes")


def test_a_directory_is_not_taken_for_a_file(tmp_path):
    refused(juggle("presets", "validate", str(tmp_path), check=False), "is a directory")
    data = json.loads(to_json(presets.load("one_ball")))
    data["robot"]["left"]["urdf"] = "static"
    path = tmp_path / "dir_urdf.json"
    path.write_text(json.dumps(data))
    refused(juggle("presets", "validate", str(path), check=False), "is a directory")


def test_robot_files_only_from_allowed_directories(tmp_path):
    """A URDF outside the project needs --allow-dir; a mesh it names is checked the same way."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text((ROOT / "static" / "panda_arm.urdf").read_text())
    data = json.loads(to_json(presets.load("one_ball")))
    for side, y in (("left", 0.32), ("right", -0.32)):
        data["robot"][side].update(
            urdf=str(urdf), base_link="panda_link0", tip_link="panda_flange", mount_xyz=[0, y, 0]
        )
    preset = tmp_path / "outside.json"
    preset.write_text(json.dumps(data))
    refused(juggle("presets", "validate", str(preset), check=False), "outside the allowed")
    ok = juggle("presets", "validate", str(preset), "--allow-dir", str(tmp_path))
    assert "valid" in ok.stdout
    # a mesh pointing out of the allowed directories is refused before DART opens it
    text = urdf.read_text().replace(
        "<geometry>", '<geometry><mesh filename="file:///etc/shadow"/>', 1
    )
    urdf.write_text(text)
    r = juggle("presets", "validate", str(preset), "--allow-dir", str(tmp_path), check=False)
    refused(r, "/etc/shadow", "outside the allowed")
    # a missing mesh is named
    urdf.write_text(text.replace("file:///etc/shadow", "meshes/link0.stl"))
    r = juggle("presets", "validate", str(preset), "--allow-dir", str(tmp_path), check=False)
    refused(r, "link0.stl", "does not exist")


def test_an_oversized_urdf_is_refused_without_reading_it(tmp_path):
    big = tmp_path / "big.urdf"
    with big.open("wb") as f:
        f.truncate(1_000_000_000)  # sparse: nothing is written, the size is what counts
    data = json.loads(to_json(presets.load("one_ball")))
    data["robot"]["left"]["urdf"] = str(big)
    preset = tmp_path / "big.json"
    preset.write_text(json.dumps(data))
    r = juggle("presets", "validate", str(preset), "--allow-dir", str(tmp_path), check=False)
    refused(r, "1000000000 bytes")


def test_an_older_preset_key_is_moved_to_its_new_place():
    data = json.loads(to_json(presets.load("one_ball")))
    rate = data["observer"].pop("alpha_learning_rate")
    data["planner"]["alpha_learning_rate"] = 0.2
    assert rate == 0.0
    assert loads(json.dumps(data)).observer.alpha_learning_rate == 0.2
