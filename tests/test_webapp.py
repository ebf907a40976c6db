"""The dashboard, tested against a real viser server through websocket clients that speak
viser's protocol like browser tabs do."""

from __future__ import annotations

import json
import math
import shutil
import socket
import time

import numpy as np
import pytest

from engine import presets
from engine.files import example_robot_data_dir
from engine.params import Params, get_value, leaves, loads, to_json
from engine.rotations import quat_z_to
from tests.conftest_web import free_port, serving, wait_for
from webapp.app import MAX_FPS, check_port, serve
from webapp.controls import RESET_NOTE, folder_path, hint, widget_kind


def _key_prefix(key: str, reset: bool) -> str:
    return f"{RESET_NOTE} {key}:" if reset else f"{key}:"


@pytest.fixture
def preset_dir(tmp_path):
    for name in ("one_ball", "two_balls"):
        shutil.copy(presets.PRESET_DIR / f"{name}.json", tmp_path / f"{name}.json")
    return tmp_path


@pytest.fixture
def served(preset_dir):
    with serving("one_ball", preset_dir=preset_dir) as s:
        yield s


@pytest.fixture
def client(served):
    c = served.client()
    yield c
    c.close()


# -- the controls are generated from the tree ---------------------------------------------------


def test_every_leaf_gets_a_widget_chosen_from_its_metadata():
    kinds = {leaf.key: widget_kind(leaf) for leaf in leaves(Params())}
    assert kinds["controller.k1"] == "slider"
    assert kinds["controller.w1"] == kinds["controller.w2"] == "number"  # spans decades
    assert kinds["controller.solver"] == "dropdown"
    assert kinds["planner.normal_law"] == "dropdown"
    assert kinds["planner.left.0.position"] == kinds["planner.left.0.normal"] == "vector3"
    assert kinds["controller.joint_weights"] == "numbers"
    assert kinds["robot.left.urdf"] == "text"
    assert kinds["balls.count"] == "slider"
    assert folder_path("planner.left.0.position") == ("planner", "left #0")
    for leaf in leaves(Params()):
        assert (RESET_NOTE in hint(leaf)) == leaf.meta.reset


def test_the_page_has_a_control_for_every_tunable_of_the_tree(served, client):
    params = served.runner.params
    for leaf in leaves(params):
        found = client.find(hint_starts=_key_prefix(leaf.key, leaf.meta.reset))
        expected = len(leaf.value) if widget_kind(leaf) == "numbers" else 1
        assert len(found) == expected, leaf.key
        if expected == 1:
            value = found[0].value
            want = leaf.value
            if isinstance(want, tuple):
                assert tuple(value) == pytest.approx(want), leaf.key
            elif isinstance(want, float):
                assert value == pytest.approx(want), leaf.key
            else:
                assert value == want, leaf.key


# -- a change reaches the engine, and every tab --------------------------------------------------


def test_a_slider_change_reaches_the_engine_and_the_other_tabs(served, client):
    other = served.client()
    try:
        k1 = client.one(hint_starts="controller.k1:")
        version = served.runner.version
        client.set_value(k1.uuid, 55.0)
        wait_for(lambda: served.runner.params.controller.k1 == 55.0)
        assert served.runner.version == version + 1
        other_k1 = other.one(hint_starts="controller.k1:")
        wait_for(lambda: other.value_of(other_k1.uuid) == 55.0)
        # the engine's own tree, changed elsewhere (another tab's preset, a script), shows too
        served.runner.update("controller.k2", 33.0)
        k2 = client.one(hint_starts="controller.k2:")
        wait_for(lambda: client.value_of(k2.uuid) == 33.0)
    finally:
        other.close()


def test_an_out_of_range_value_is_refused_with_a_message_and_the_control_put_back(served, client):
    k1 = client.one(hint_starts="controller.k1:")
    before = served.runner.params
    client.set_value(k1.uuid, 500.0)  # beyond the slider: a hand-made message
    wait_for(
        lambda: any("refused" in m and "controller.k1" in m for m in served.dashboard.messages)
    )
    assert served.runner.params == before
    wait_for(lambda: client.value_of(k1.uuid) == before.controller.k1)
    wait_for(lambda: any(n["color"] == "red" for n in client.notifications))
    client.set_value(k1.uuid, math.nan)
    served.dashboard.edits.wait_idle()
    time.sleep(0.2)
    assert served.runner.params == before


def test_dragging_an_impact_point_gizmo_changes_the_parameter_and_its_numbers(served, client):
    from viser import _messages

    name, marker = "/impact_gizmos/left_1", "/impact_points/left_1"
    wait_for(lambda: name in client.scene and marker in client.scene)
    old = served.runner.params.planner.left[1]
    new_pos = (old.position[0] + 0.03, old.position[1], old.position[2] + 0.02)
    wxyz = tuple(float(x) for x in quat_z_to(old.normal))
    client.send(_messages.TransformControlsUpdateMessage(name, wxyz, new_pos))
    wait_for(lambda: served.runner.params.planner.left[1].position == pytest.approx(new_pos))
    assert served.runner.params.planner.left[1].normal == old.normal  # only moved
    numbers = client.one(hint_starts="planner.left.1.position:")
    wait_for(lambda: tuple(client.value_of(numbers.uuid)) == pytest.approx(new_pos))
    wait_for(lambda: tuple(client.scene[marker].get("position", ())) == pytest.approx(new_pos))
    # and the numbers move the gizmo
    pos_input = client.one(hint_starts="planner.left.1.position:")
    client.set_value(pos_input.uuid, [0.5, 0.2, 0.5])
    wait_for(lambda: served.runner.params.planner.left[1].position == (0.5, 0.2, 0.5))
    wait_for(
        lambda: tuple(client.scene[name].get("position", ())) == pytest.approx((0.5, 0.2, 0.5))
    )


def test_the_scene_is_updated_while_someone_watches_and_never_past_its_cap(served, client):
    """Behaviour, not speed: frames flow while a tab is open (how many depends on the
    machine; the benchmark measures it), never more than MAX_FPS, none when nobody watches."""
    wait_for(lambda: served.dashboard.frames_drawn > 0)
    n0, t0 = served.dashboard.frames_drawn, time.perf_counter()
    time.sleep(2.0)
    rate = (served.dashboard.frames_drawn - n0) / (time.perf_counter() - t0)
    assert 5.0 <= rate <= MAX_FPS + 1.0
    client.close()
    wait_for(lambda: not served.server.get_clients())
    time.sleep(0.2)
    n1 = served.dashboard.frames_drawn
    time.sleep(0.5)
    assert served.dashboard.frames_drawn == n1  # nobody watching: nothing drawn


def test_the_live_plots_exist_and_fill(served, client):
    titles = {
        "Hits and drops",
        "Impact error [mm]",
        "QP solve time [µs]",
        "Manipulability √det(JJᵀ)",
        "Slack norms",
    }

    def charts():
        with client._lock:
            return {
                g.props.get("title"): g for g in client.gui.values() if g.type == "GuiUplotMessage"
            }

    assert titles <= set(charts())

    def filled(title):
        data = charts()[title].props.get("data")
        return data is not None and len(np.asarray(data[0])) >= 2

    for title in titles - {"Impact error [mm]"}:
        wait_for(lambda t=title: filled(t), timeout=15)
    wait_for(lambda: filled("Impact error [mm]"), timeout=30)  # needs a few hits


# -- run controls and status --------------------------------------------------------------------


def test_pause_stops_the_engine_and_step_advances_it(served, client):
    wait_for(lambda: served.runner.status().sim_time > 0.2)
    client.click(client.one(label="Pause").uuid)
    wait_for(lambda: served.runner.status().state == "paused")
    t = served.runner.status().sim_time
    time.sleep(0.3)
    assert served.runner.status().sim_time == t
    wait_for(lambda: client.find(label="Resume"))
    step = client.one(label="Step")
    ticks = client.one(label="ticks per step")
    client.set_value(ticks.uuid, 25)
    wait_for(lambda: served.dashboard.step_ticks.value == 25)
    client.click(step.uuid)
    wait_for(lambda: served.runner.status().sim_time == pytest.approx(t + 0.025, abs=1e-9))
    client.click(client.one(label="Resume").uuid)
    wait_for(lambda: served.runner.status().sim_time > t + 0.2)


# -- presets ---------------------------------------------------------------------------------------


def test_a_preset_round_trips_through_save_and_load(served, client, preset_dir):
    k1 = client.one(hint_starts="controller.k1:")
    client.set_value(k1.uuid, 61.0)
    wait_for(lambda: served.runner.params.controller.k1 == 61.0)
    tuned = served.runner.params

    client.set_value(client.one(label="save as").uuid, "round_trip")
    client.click(client.one(label="Save").uuid)
    path = preset_dir / "round_trip.json"
    wait_for(path.exists)
    assert presets.load(str(path)) == tuned
    dropdown = client.one(label="preset")
    wait_for(lambda: "round_trip" in client.gui[dropdown.uuid].props["options"])

    client.set_value(k1.uuid, 20.0)
    wait_for(lambda: served.runner.params.controller.k1 == 20.0)
    client.set_value(dropdown.uuid, "round_trip")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: served.runner.params == tuned)
    wait_for(lambda: client.value_of(k1.uuid) == 61.0)

    # saving again over it asks first, and only "Overwrite" replaces the file
    client.set_value(k1.uuid, 62.0)
    wait_for(lambda: served.runner.params.controller.k1 == 62.0)
    client.click(client.one(label="Save").uuid)
    cancel = client.one(label="Cancel")
    assert presets.load(str(path)).controller.k1 == 61.0
    client.click(cancel.uuid)
    wait_for(lambda: not client.find(label="Cancel"))
    assert presets.load(str(path)).controller.k1 == 61.0
    client.click(client.one(label="Save").uuid)
    client.click(client.one(label="Overwrite").uuid)
    wait_for(lambda: presets.load(str(path)).controller.k1 == 62.0)


def test_a_bad_preset_name_is_refused(served, client, preset_dir):
    client.set_value(client.one(label="save as").uuid, "../evil")
    client.click(client.one(label="Save").uuid)
    wait_for(lambda: any("not allowed" in m for m in served.dashboard.messages))
    assert not list(preset_dir.parent.glob("evil*"))
    assert sorted(p.name for p in preset_dir.iterdir()) == ["one_ball.json", "two_balls.json"]


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"{not json", "not valid JSON"),
        (json.dumps({"controller": {"k1": 1e9}}).encode(), "controller.k1"),
        (json.dumps({"controller": {"no_such_gain": 1}}).encode(), "unknown key"),
        (json.dumps({"robot": {"left": {"urdf": "static/missing.urdf"}}}).encode(), "robot"),
        (b"\xff\xfe\x00", "refused"),
    ],
)
def test_uploading_a_bad_file_is_refused_and_changes_nothing(served, client, content, why):
    before, version = served.runner.params, served.runner.version
    upload = client.one(label="Upload JSON")
    client.upload(upload.uuid, "bad.json", content)
    wait_for(lambda: any("refused" in m and why in m for m in served.dashboard.messages))
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before
    assert served.runner.version == version


def test_uploading_a_good_file_loads_it(served, client, preset_dir):
    upload = client.one(label="Upload JSON")
    client.upload(upload.uuid, "two.json", (preset_dir / "two_balls.json").read_bytes())
    wait_for(lambda: served.runner.params.balls.count == 2)
    count = client.one(hint_starts="balls.count:")
    wait_for(lambda: client.value_of(count.uuid) == 2)


def test_a_preset_with_more_impact_points_rebuilds_the_controls_and_gizmos(
    served, client, preset_dir
):
    data = json.loads((preset_dir / "one_ball.json").read_text())
    points = data["planner"]["left"]
    points.append({"position": [0.75, 0.25, 0.45], "normal": [0.0, -0.27, 0.963]})
    (preset_dir / "four_left.json").write_text(json.dumps(data))
    upload = client.one(label="Upload JSON")
    client.upload(upload.uuid, "four_left.json", (preset_dir / "four_left.json").read_bytes())
    wait_for(lambda: len(served.runner.params.planner.left) == 4)
    new = client.one(hint_starts="planner.left.3.position:")
    assert tuple(new.value) == (0.75, 0.25, 0.45)
    wait_for(lambda: "/impact_gizmos/left_3" in client.scene)
    # and back: the extra point's controls and gizmo go away
    client.set_value(client.one(label="preset").uuid, "one_ball")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: len(served.runner.params.planner.left) == 3)
    wait_for(lambda: not client.find(hint_starts="planner.left.3.position:"))
    wait_for(lambda: "/impact_gizmos/left_3" not in client.scene)
    assert len(client.find(hint_starts="planner.left.2.position:")) == 1
    wait_for(lambda: any("preset one_ball: loaded" in m for m in served.dashboard.messages))


def test_download_gives_the_current_tuning_as_json(served, client):
    client.click(client.one(label="Download JSON").uuid)
    download = wait_for(lambda: next(iter(client.downloads.values()), None))
    wait_for(lambda: download["parts"])
    text = b"".join(download["parts"][i] for i in sorted(download["parts"])).decode()
    assert download["filename"].endswith(".json")
    assert loads(text) == served.runner.params
    assert text == to_json(served.runner.params)


def test_a_reset_only_change_waits_for_reset_then_applies(served, client):
    blade = client.one(hint_starts=_key_prefix("robot.racket.blade_radius_m", True))
    client.set_value(blade.uuid, 0.09)
    wait_for(lambda: served.runner.status().pending_reset == ("robot.racket.blade_radius_m",))
    assert get_value(served.runner.params, "robot.racket.blade_radius_m") == 0.09
    client.click(client.one(label="Reset").uuid)
    wait_for(lambda: served.runner.status().pending_reset == ())
    wait_for(lambda: served.runner.status().state == "running")

    def blade_radii():  # the redrawn world's thin cylinders, as the tab received them
        scales = client.scene.get("/robot/cylinder", {}).get("batched_scales")
        if scales is None:
            return []
        xyz = np.asarray(scales, dtype=float).reshape(-1, 3)
        return [r for r, _, h in xyz if h < 0.01]

    wait_for(lambda: blade_radii() and all(abs(r - 0.09) < 1e-6 for r in blade_radii()))


# -- serving ----------------------------------------------------------------------------------


def test_serve_refuses_a_busy_port_with_a_clear_message(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code = serve(presets.load("one_ball"), host="127.0.0.1", port=port)
    assert code != 0
    assert f"port {port} is in use" in capsys.readouterr().err


def test_a_free_port_passes_the_check():
    check_port("127.0.0.1", free_port())


# -- robots with meshes ------------------------------------------------------------------------


@pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data is not installed")
def test_switching_to_a_mesh_robot_redraws_its_meshes_and_back(served, client, preset_dir):
    shutil.copy(presets.PRESET_DIR / "panda_pair.json", preset_dir / "panda_pair.json")
    served.dashboard.preset_list.options = presets.list_presets(preset_dir)
    assert not any(n.startswith("/robot/mesh_") for n in client.scene)
    client.set_value(client.one(label="preset").uuid, "panda_pair")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: any(n.startswith("/robot/mesh_") for n in client.scene), timeout=60)
    meshes = [v for n, v in client.scene.items() if n.startswith("/robot/mesh_")]
    assert all(len(m["vertices"]) > 0 and len(m["faces"]) > 0 for m in meshes)
    wait_for(lambda: any("held" in m for m in served.dashboard.messages))
    client.set_value(client.one(label="preset").uuid, "one_ball")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: not any(n.startswith("/robot/mesh_") for n in client.scene), timeout=60)
    assert "/robot/box" in client.scene


def test_find_home_pose_sets_both_homes_through_the_runner(served, client):
    before = served.runner.params.robot
    client.click(client.one(label="Find home pose").uuid)
    wait_for(lambda: any("home poses set" in m for m in served.dashboard.messages), timeout=60)
    after = served.runner.params.robot
    assert after.left.home != before.left.home and after.right.home != before.right.home
    wait_for(lambda: "robot.left.home" in served.runner.status().pending_reset)
