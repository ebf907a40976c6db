"""The dashboard, tested against a real viser server through websocket clients that speak
viser's protocol like browser tabs do."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from engine import presets
from engine.files import example_robot_data_dir
from engine.params import Params, get_value, leaves, loads, to_json
from engine.rotations import quat_z_to
from tests.conftest_web import Client, free_port, serving, wait_for
from webapp.app import MAX_FPS, check_port, serve
from webapp.controls import (
    CHANGED_MARK,
    RESET_NOTE,
    TYPED,
    folder_path,
    hint,
    label,
    slider_spec,
    widget_kind,
)
from webapp.entry import DRAFT_MARK
from webapp.replay import read_npz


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
    tree = {leaf.key: leaf for leaf in leaves(Params())}
    kinds = {key: widget_kind(leaf) for key, leaf in tree.items()}
    assert kinds["controller.k1"] == kinds["controller.w1"] == kinds["balls.count"] == "number"
    assert not slider_spec(tree["controller.k1"]).log  # 0–200: a linear slider
    assert slider_spec(tree["controller.w1"]).log  # 0.001–1e6: a log₁₀ slider
    assert slider_spec(tree["controller.w2"]).marks[0] == (-3.0, "1e-3")
    assert kinds["controller.solver"] == "dropdown"
    assert kinds["planner.normal_law"] == "dropdown"
    assert kinds["planner.left.0.position"] == kinds["planner.left.0.normal"] == "vector3"
    assert kinds["controller.joint_weights"] == "numbers"
    assert kinds["robot.left.urdf"] == "text"
    assert folder_path("planner.left.0.position") == ("planner", "left #0")
    for leaf in tree.values():
        assert (RESET_NOTE in hint(leaf)) == leaf.meta.reset
    # human labels with units; the key stays in the hint
    assert label(tree["controller.k1"]) == "k₁ (position) [1/s]"
    assert label(tree["planner.alpha"]) == "α (model)"
    assert label(tree["world.alpha"]) == "α (world)"
    assert label(tree["planner.flight_time_s"]) == "flight time [s]"
    assert label(tree["world.dt_s"]) == "time step Δt [s] ↻"
    assert hint(tree["controller.k1"]).startswith("controller.k1: ")


def _number_value(leaf, shown):
    """What a control shows, as the tree's value (a log slider shows log₁₀)."""
    spec = slider_spec(leaf)
    if spec is not None and spec.log:
        return 10.0**shown
    return shown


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
            elif isinstance(want, (float, int)) and not isinstance(want, bool):
                assert _number_value(leaf, value) == pytest.approx(want, rel=1e-6), leaf.key
            else:
                assert value == want, leaf.key
        if widget_kind(leaf) == "number":  # and a field to type it into
            typed = client.find(hint_starts=f"{leaf.key}{TYPED}:")
            assert len(typed) == 1, leaf.key
            assert float(typed[0].value) == pytest.approx(leaf.value), leaf.key


def test_advanced_fields_are_folded_away_and_sections_have_human_names(served, client):
    folders = {g.uuid: g for g in client.find() if g.type == "GuiFolderMessage"}
    by_label = {g.props["label"]: g for g in folders.values()}
    assert {"Controller (QP)", "Planner", "World (truth)", "Observer (Kalman)"} <= set(by_label)
    braking = client.one(hint_starts="controller.braking:")  # an advanced field
    parent = folders[client.gui[braking.uuid].container]
    assert parent.props["label"] == "advanced" and not parent.props["expand_by_default"]
    assert folders[parent.container].props["label"] == "Controller (QP)"
    k1 = client.one(hint_starts="controller.k1:")
    assert folders[client.gui[k1.uuid].container].props["label"] == "Controller (QP)"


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
        typed = other.one(hint_starts=f"controller.k1{TYPED}:")
        wait_for(lambda: other.value_of(typed.uuid) == "55")  # its field follows
        # the engine's own tree, changed elsewhere (another tab's preset, a script), shows too
        served.runner.update("controller.k2", 33.0)
        k2 = client.one(hint_starts="controller.k2:")
        wait_for(lambda: client.value_of(k2.uuid) == 33.0)
    finally:
        other.close()


def test_typed_values_act_only_when_committed(served, client):
    """Typing "45" never sets 4; Enter commits; a refused or unreadable entry puts the
    engine's value back in every tab, with the reason."""
    other = served.client()
    try:
        k1 = client.one(hint_starts=f"controller.k1{TYPED}:").uuid
        other_k1 = other.one(hint_starts=f"controller.k1{TYPED}:").uuid
        for text in ("4", "45"):
            client.set_value(k1, text)
        wait_for(lambda: served.dashboard.drafts.pending().get(k1) == "45")
        assert served.runner.params.controller.k1 == 40.0  # a draft acts on nothing
        assert client.value_of(k1) == "45"
        wait_for(lambda: any(DRAFT_MARK in (g.props.get("label") or "") for g in client.find()))
        client.submit(k1)  # Enter
        wait_for(lambda: served.runner.params.controller.k1 == 45.0)
        client.type(k1, "5000")
        wait_for(lambda: any("refused" in m and "5000" in m for m in served.dashboard.messages))
        wait_for(lambda: client.value_of(k1) == "45" and other.value_of(other_k1) == "45")
        assert served.runner.params.controller.k1 == 45.0
        for bad, why in (("abc", "is not a number"), ("", "empty")):
            client.type(k1, bad)
            wait_for(lambda why=why: any(why in m for m in served.dashboard.messages))
            wait_for(lambda: client.value_of(k1) == "45")  # never left blank
        w1 = client.one(hint_starts=f"controller.w1{TYPED}:").uuid
        client.type(w1, "1e5")  # scientific notation
        wait_for(lambda: served.runner.params.controller.w1 == 1e5)
        wait_for(lambda: client.value_of(w1) == "100000")
    finally:
        other.close()


def test_a_draft_is_committed_when_the_tab_does_something_else(served, client):
    k1 = client.one(hint_starts=f"controller.k1{TYPED}:").uuid
    client.set_value(k1, "52")
    wait_for(lambda: served.dashboard.drafts.pending())
    trails = client.one(label="trails").uuid
    client.set_value(trails, False)  # another control: the field was left
    wait_for(lambda: served.runner.params.controller.k1 == 52.0)
    assert not served.dashboard.drafts.pending()


def test_a_vector_typed_into_its_boxes_is_a_draft_too(served, client):
    normal = client.one(hint_starts="planner.left.1.normal:").uuid
    client.set_value(normal, [0.0, -0.2, 0.98])
    wait_for(lambda: served.dashboard.drafts.pending())
    assert served.runner.params.planner.left[1].normal == (0.0, -0.27, 0.963)
    client.submit(normal)
    wait_for(lambda: served.runner.params.planner.left[1].normal == (0.0, -0.2, 0.98))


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
    pos_input = numbers  # (the changes list now has a reset button with the same key)
    client.type(pos_input.uuid, [0.5, 0.2, 0.5])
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
        "Hits, and drops (right axis)",
        "Impact error per hit (ball vs plan)",
        "Landing error per throw (arrival vs aim)",
        "Blade position error (k₁ acts on it)",
        "Blade normal error (k₁ normal acts on it)",
        "Highest joint acceleration, jerk / limit",
        "QP solve time (median of each sample)",
        "Manipulability √det(JJᵀ)",
        "Slack norms ‖ν₁‖ (solid), ‖ν₂‖ (dashed)",
    }

    def charts():
        with client._lock:
            return {
                g.props.get("title"): g for g in client.gui.values() if g.type == "GuiUplotMessage"
            }

    wait_for(lambda: titles <= set(charts()))  # each tab gets its own plots panel
    for chart in charts().values():  # a unit on every axis, and room for the top tick
        axes = chart.props["axes"]
        assert all(axis.get("label") for axis in axes), chart.props["title"]
        assert chart.props["padding"][0] > 0

    def filled(title):
        data = charts()[title].props.get("data")
        return data is not None and len(np.asarray(data[0])) >= 2

    per_event = {"Impact error per hit (ball vs plan)", "Landing error per throw (arrival vs aim)"}
    for title in titles - per_event:
        wait_for(lambda t=title: filled(t), timeout=15)
    qp = charts()["QP solve time (median of each sample)"].props["data"]
    assert min(np.asarray(qp[1])) > 0.5  # no made-up sample before the first solve
    manip = charts()["Manipulability √det(JJᵀ)"].props["data"]
    assert min(np.asarray(manip[1])) > 0.0  # nor a zero before the controllers ran
    wait_for(lambda: filled("Impact error per hit (ball vs plan)"), timeout=30)  # a few hits
    wait_for(lambda: filled("Landing error per throw (arrival vs aim)"), timeout=30)
    # a reset clears every chart, the per-hit ones too
    client.click(client.one(label="Reset").uuid)
    wait_for(
        lambda: (
            len(np.asarray(charts()["Impact error per hit (ball vs plan)"].props["data"][0])) < 2
        )
    )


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
    # an unsaved change: Load asks before it throws it away
    client.click(client.one(label="Keep my changes").uuid)
    wait_for(
        lambda: any("changes to `round_trip` are kept" in m for m in served.dashboard.messages)
    )
    assert served.runner.params.controller.k1 == 20.0
    stale = {g.uuid for g in client.find(label="Discard and load")}  # the first question's
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: {g.uuid for g in client.find(label="Discard and load")} - stale)
    (fresh,) = [g for g in client.find(label="Discard and load") if g.uuid not in stale]
    client.click(fresh.uuid)
    wait_for(lambda: served.runner.params == tuned, timeout=30)  # a reset: the world rebuilt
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


# -- the tuning's state: changes, reset, undo ---------------------------------------------------


def _label_of(client, uuid):
    with client._lock:
        return client.gui[uuid].props.get("label") or ""


def test_a_change_is_marked_and_can_be_reset_undone_and_redone(served, client):
    k1 = client.one(hint_starts=f"controller.k1{TYPED}:").uuid
    assert not _label_of(client, k1).endswith(CHANGED_MARK)
    client.type(k1, "55")
    wait_for(lambda: served.runner.params.controller.k1 == 55.0)
    wait_for(lambda: _label_of(client, k1).endswith(CHANGED_MARK))  # differs from the preset
    reset = client.one(label="↺ k₁ (position) → 40")  # a reset of its own, to the preset's
    wait_for(lambda: any("1 change" in (g.props.get("_markdown") or "") for g in client.find()))
    client.click(reset.uuid)
    wait_for(lambda: served.runner.params.controller.k1 == 40.0)
    wait_for(lambda: not _label_of(client, k1).endswith(CHANGED_MARK))
    wait_for(lambda: client.value_of(k1) == "40")
    edits = client.one(label="edits").uuid
    client.press(edits, "↶ Undo")  # the reset undone: 55 again
    wait_for(lambda: served.runner.params.controller.k1 == 55.0)
    client.press(edits, "↶ Undo")  # the typed value undone: 40
    wait_for(lambda: served.runner.params.controller.k1 == 40.0)
    client.press(edits, "↷ Redo")
    wait_for(lambda: served.runner.params.controller.k1 == 55.0)
    wait_for(lambda: client.value_of(k1) == "55")
    client.type(client.one(hint_starts=f"controller.k2{TYPED}:").uuid, "25")
    wait_for(lambda: served.runner.params.controller.k2 == 25.0)
    client.press(edits, "Revert all")
    wait_for(lambda: served.runner.params == served.dashboard.tuning.baseline)
    client.press(edits, "↶ Undo")  # a revert is one step too
    wait_for(lambda: served.runner.params.controller.k2 == 25.0)
    assert served.runner.params.controller.k1 == 55.0


def test_loading_a_preset_keeps_the_folders_and_proposes_its_name(served, client, preset_dir):
    folders = dict(served.dashboard.controls.folders)
    client.set_value(client.one(label="preset").uuid, "two_balls")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: served.runner.params.balls.count == 2)
    assert served.dashboard.controls.folders == folders  # the same folders: opened stay open
    wait_for(lambda: client.value_of(client.one(label="save as").uuid) == "two_balls")
    assert served.dashboard.tuning.name == "two_balls" and not served.dashboard.tuning.dirty
    # a tree of another shape adds and removes only what differs
    data = json.loads((preset_dir / "two_balls.json").read_text())
    data["planner"]["left"].append({"position": [0.75, 0.25, 0.45], "normal": [0, -0.27, 0.963]})
    client.upload(client.one(label="Upload JSON").uuid, "four.json", json.dumps(data).encode())
    wait_for(lambda: "planner.left.3" in served.dashboard.controls.folders)
    kept = served.dashboard.controls.folders
    assert all(kept[k] is v for k, v in folders.items())


def test_every_bad_key_of_an_upload_is_named(served, client):
    bad = {"controller": {"k1": 1e9, "w1": "x"}, "planner": {"alpha": 7}, "bogus": 1}
    client.upload(client.one(label="Upload JSON").uuid, "bad.json", json.dumps(bad).encode())
    wait_for(lambda: any("4 bad entries" in m for m in served.dashboard.messages))
    message = next(m for m in served.dashboard.messages if "4 bad entries" in m)
    for key in ("controller.k1", "controller.w1", "planner.alpha", "bogus"):
        assert key in message


# -- the buttons say what they did -------------------------------------------------------------


def test_launch_drop_all_and_step_say_what_they_did(served, client):
    wait_for(lambda: served.runner.snapshot().ball_active.any(), timeout=15)
    balls = client.one(label="balls").uuid
    client.press(balls, "Launch a ball")  # one ball configured, and it is in play
    wait_for(lambda: any("nothing to launch" in m for m in served.dashboard.messages))
    wait_for(lambda: served.runner.snapshot().hits >= 1, timeout=15)
    client.press(balls, "Drop all")
    wait_for(lambda: any("dropped 1 ball" in m for m in served.dashboard.messages))
    snap = wait_for(lambda: (s := served.runner.snapshot()).drops >= 1 and s)
    assert snap.consecutive == 0  # a drop ends the run of hits
    client.click(client.one(label="Step").uuid)  # running: it pauses first, and says so
    wait_for(
        lambda: any("paused, then stepped 1 tick (1 ms)" in m for m in served.dashboard.messages)
    )
    assert served.runner.status().state == "paused"
    wait_for(
        lambda: any(
            f"{served.runner.status().sim_time:.3f} s" in (g.props.get("_markdown") or "")
            for g in client.find()
        )
    )


# -- the replay --------------------------------------------------------------------------------


def test_scrubbing_the_replay_pauses_and_shows_that_moment(served, client):
    wait_for(lambda: served.runner.status().sim_time > 1.5, timeout=20)
    timeline = client.one(label="replay t [s]").uuid
    start, _ = served.dashboard.replay.span()
    t = round(start + 0.5, 2)
    client.set_value(timeline, t)
    wait_for(lambda: served.runner.status().state == "paused")
    wait_for(lambda: served.dashboard._replay_drawn == t)
    frame = served.dashboard.replay.at(t)
    shown = frame.balls[frame.active]
    assert len(shown)
    ball = "/balls/ball_0"
    wait_for(
        lambda: (
            tuple(client.scene[ball].get("position", ()))
            == pytest.approx(tuple(shown[0]), abs=1e-4)
        )
    )
    client.press(client.one(label="jump").uuid, "Live")
    wait_for(lambda: served.dashboard.replay_t is None)


def test_a_draft_left_alone_is_committed_after_a_pause(served, client):
    served.dashboard.drafts.idle_s = 0.5
    k2 = client.one(hint_starts=f"controller.k2{TYPED}:").uuid
    client.set_value(k2, "2.5e1")
    wait_for(lambda: served.runner.params.controller.k2 == 25.0)
    wait_for(lambda: client.value_of(k2) == "25")


def test_an_exported_replay_opens_with_juggle_replay(served, client, tmp_path):
    wait_for(lambda: served.runner.status().sim_time > 1.5, timeout=20)
    client.click(client.one(label="Export replay (.npz)").uuid)
    download = wait_for(lambda: next(iter(client.downloads.values()), None))
    assert download["filename"].endswith(".npz")
    wait_for(lambda: download["parts"] and sum(map(len, download["parts"].values())) > 1000)
    time.sleep(0.5)  # every part
    path = tmp_path / download["filename"]
    path.write_bytes(b"".join(download["parts"][i] for i in sorted(download["parts"])))
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "replay", str(path), "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for line in proc.stdout:
            if "dashboard at" in line:
                break
        tab = Client(f"ws://127.0.0.1:{port}/")
        try:
            wait_for(lambda: tab.replayed)
            _, frames = read_npz(path)

            def status():
                return " ".join(g.props.get("_markdown") or "" for g in tab.find())

            wait_for(lambda: f"file {path.name}" in status(), timeout=20)
            assert tab.one(label="Resume")  # the engine paused on the file's tuning
            assert f"{len(frames)} frames" in status()
            last = frames[-1]
            # drawn as recorded: the ball in play where it was in the file's first frame shown
            shown = frames[0] if last.counters[3] == frames[0].counters[3] else None
            if shown is not None and shown.active.any():
                i = int(np.flatnonzero(shown.active)[0])
                wait_for(
                    lambda: (
                        tuple(tab.scene.get(f"/balls/ball_{i}", {}).get("position", ()))
                        == pytest.approx(tuple(shown.balls[i]), abs=1e-4)
                    )
                )
        finally:
            tab.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
