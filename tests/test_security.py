"""The dashboard is safe to leave open: what a client may send, and who may connect.

Each test talks to a real viser server through its websocket protocol (or plain HTTP), as a
hostile client would: hand-made messages, raw frames, foreign headers. Everything stays on
127.0.0.1; a token is forced on there (``require_token=True``) where the test needs one.
"""

from __future__ import annotations

import http.client
import json
import logging
import math
import shutil
import signal
import subprocess
import sys
import time
import uuid as uuidlib

import pytest
import websockets.exceptions
from viser import _messages

from engine import presets
from engine.params import Params, loads, to_dict, to_json
from tests.conftest_web import Client, free_port, serving, wait_for
from webapp import guard as guardlib


@pytest.fixture
def preset_dir(tmp_path):
    d = tmp_path / "presets"
    d.mkdir()
    for name in ("one_ball", "two_balls"):
        shutil.copy(presets.PRESET_DIR / f"{name}.json", d / f"{name}.json")
    return d


@pytest.fixture
def served(preset_dir):
    with serving("one_ball", preset_dir=preset_dir) as s:
        yield s


@pytest.fixture
def client(served):
    c = served.client()
    yield c
    c.close()


def _guard_lines(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "webapp.guard"]


def _refusal(port: int, *, path: str = "/", headers: dict[str, str]) -> int:
    """Status of a websocket upgrade with exactly these headers (Host included)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        base = {
            "Upgrade": "websocket",
            "Connection": "Upgrade",
            "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
            "Sec-WebSocket-Version": "13",
            "Sec-WebSocket-Protocol": "viser-v1.1.1",
        }
        for k, v in {**base, **headers}.items():
            conn.putheader(k, v)
        conn.endheaders()
        return conn.getresponse().status
    finally:
        conn.close()


def _http_get(port: int, path: str, headers: dict[str, str] | None = None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", path, headers=headers or {})
        response = conn.getresponse()
        return response.status, dict(response.getheaders()), response.read()
    finally:
        conn.close()


def _no_session(url: str, headers: dict[str, str] | None = None) -> int:
    """Connect like a tab would; the upgrade must be refused: its HTTP status."""
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        Client(url, headers=headers)
    return e.value.response.status_code


def _sync(served, client) -> None:
    """Wait until the server has handled everything this client sent so far: a tab's
    messages are handled in order, so once a later one has acted, the earlier ones have."""
    trails = client.one(label="trails").uuid
    for on in (False, True):
        client.set_value(trails, on)
        wait_for(lambda on=on: served.dashboard.scene.show_trails is on)
    served.dashboard.edits.wait_idle()


# -- 1. presets only by name from the preset directory -----------------------------------------


def test_load_named_takes_only_a_plain_name_of_the_directory(preset_dir, tmp_path):
    assert presets.load_named("one_ball", preset_dir) == presets.load("one_ball", preset_dir)
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text((preset_dir / "two_balls.json").read_text())
    for bad in (
        "/etc/passwd",
        str(elsewhere),
        "../elsewhere",
        "one_ball.json",
        "presets/one_ball",
        "",
        "no_such_preset",
    ):
        with pytest.raises(presets.PresetError) as e:
            presets.load_named(bad, preset_dir)
        assert "JSON" not in e.value.message and "file" not in e.value.message, bad


@pytest.mark.parametrize("value", ["/etc/passwd", "/nonexistent.json", "ELSEWHERE", "../x"])
def test_the_preset_dropdown_takes_only_its_options(served, client, tmp_path, value, caplog):
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(json.dumps({"balls": {"count": 2}}))
    value = str(elsewhere) if value == "ELSEWHERE" else value
    dropdown = client.one(label="preset")
    client.set_value(dropdown.uuid, value)
    client.click(client.one(label="Load").uuid)
    outcomes = ("loaded and reset", "JSON", "no preset", "cannot read")
    wait_for(lambda: any(w in m for m in served.dashboard.messages for w in outcomes))
    served.dashboard.edits.wait_idle()
    assert served.runner.params.balls.count == 1  # nothing from elsewhere was loaded
    leaks = ("not valid JSON", "no preset file", "cannot read", "unknown key")  # file facts
    assert not [m for m in served.dashboard.messages if any(w in m for w in leaks)]
    assert any("preset one_ball: loaded" in m for m in served.dashboard.messages)
    assert served.dashboard.preset_list.value == "one_ball"
    wait_for(lambda: client.value_of(dropdown.uuid) == "one_ball")  # put back
    assert any("not one of its options" in line for line in _guard_lines(caplog))


def test_the_dashboard_loads_a_preset_only_by_name(served, preset_dir):
    """Behind the guard too: the dashboard itself never reads a path."""
    before = served.runner.params
    served.dashboard.edits.call(lambda: served.dashboard._load(str(preset_dir / "two_balls.json")))
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before
    assert "is not a preset name" in served.dashboard.messages[-1]


# -- 2. a client may change only values ---------------------------------------------------------


def test_a_client_cannot_rewrite_a_buttons_props(served, client, capfd, caplog):
    pause = client.one(label="Pause")
    client.send(_messages.GuiUpdateMessage(pause.uuid, {"props": {}}))
    client.click(pause.uuid)
    wait_for(lambda: served.runner.status().state == "paused")
    wait_for(lambda: client.find(label="Resume"))  # the update loop relabels it
    time.sleep(1.2)  # the loop refreshes the status every 0.25 s
    assert "update loop error" not in capfd.readouterr().err
    assert any("may change only a value, not props" in line for line in _guard_lines(caplog))


def test_a_client_cannot_remove_a_control(served, client, caplog):
    reset = client.one(label="Reset")
    client.send(_messages.GuiUpdateMessage(reset.uuid, {"removed": True}))
    wait_for(lambda: served.runner.status().sim_time > 0.5)
    client.click(reset.uuid)
    wait_for(lambda: served.runner.status().sim_time < 0.4)
    assert any("may change only a value, not removed" in line for line in _guard_lines(caplog))


def test_a_client_cannot_detach_a_control_from_the_engine(served, client, caplog):
    k1 = client.one(hint_starts="controller.k1:")
    client.send(_messages.GuiUpdateMessage(k1.uuid, {"update_cb": []}))
    client.send(_messages.GuiUpdateMessage(k1.uuid, {"value": 50.0, "update_cb": []}))
    client.set_value(k1.uuid, 55.0)
    wait_for(lambda: served.runner.params.controller.k1 == 55.0)
    assert sum("not update_cb" in line for line in _guard_lines(caplog)) == 1
    assert sum("not value, update_cb" in line for line in _guard_lines(caplog)) == 1


def test_messages_the_page_never_sends_are_dropped(served, client, caplog):
    client.send(_messages.ShareUrlRequest())  # would publish the dashboard on the internet
    client.send(_messages.GuiFormSubmitMessage("x"))
    wait_for(lambda: len(_guard_lines(caplog)) >= 2)
    assert all("is not accepted" in line for line in _guard_lines(caplog))
    assert client.open


# -- 3. who gets a session ------------------------------------------------------------------------


def test_a_page_of_another_origin_gets_no_session(served, caplog):
    ws = f"ws://127.0.0.1:{served.port}"
    assert _no_session(ws, {"Origin": "http://evil.example.com"}) == 403
    assert _no_session(ws, {"Origin": f"http://localhost:{served.port}"}) == 403  # not the Host
    assert _no_session(ws, {"Origin": "null"}) == 403
    assert not served.server.get_clients()
    # a name that an attacker's DNS points at 127.0.0.1 (DNS rebinding) gets nothing either
    evil = f"evil.example.com:{served.port}"
    assert _refusal(served.port, headers={"Host": evil, "Origin": f"http://{evil}"}) == 403
    assert _http_get(served.port, "/", {"Host": evil})[0] == 403
    assert sum("refused a request" in line for line in _guard_lines(caplog)) == 5
    # the dashboard's own page, and a client without Origin on this machine, do
    own = served.client(headers={"Origin": f"http://127.0.0.1:{served.port}"})
    other = served.client()
    try:
        wait_for(lambda: len(served.server.get_clients()) == 2)
    finally:
        own.close()
        other.close()


def test_with_a_token_nothing_is_served_without_it():
    with serving("one_ball", require_token=True) as served:
        token, port = served.guard.token, served.port
        assert token and len(token) >= 32
        ws = f"ws://127.0.0.1:{port}"
        assert _no_session(ws + "/") == 403
        assert _no_session(ws + "/?token=wrong") == 403
        assert _no_session(ws + "/", {"Cookie": f"{served.guard.cookie_name}=wrong"}) == 403
        assert _no_session(ws + "/", {"Cookie": f"{guardlib.COOKIE_PREFIX}1={token}"}) == 403
        assert _http_get(port, "/")[0] == 403
        assert _http_get(port, "/?token=wrong")[0] == 403
        # the printed URL sets a cookie for this port and leads to the page without the token
        status, headers, _ = _http_get(port, f"/?token={token}&darkMode")
        assert status == 302
        assert headers["Location"] == "/?darkMode="
        cookie = headers["Set-Cookie"]
        assert cookie.startswith(f"{served.guard.cookie_name}={token};")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        jar = {"Cookie": cookie.split(";")[0]}
        status, _, body = _http_get(port, "/", jar)
        assert status == 200 and b"<html" in body.lower()
        # the websocket with that cookie (a browser) or with ?token= (a script)
        for c in (served.client(query="", headers=jar), served.client(query=f"?token={token}")):
            try:
                assert c.one(label="Pause")
            finally:
                c.close()


def test_the_token_policy_follows_the_address():
    for host in ("127.0.0.1", "127.0.0.2", "localhost", "::1", "[::1]", "::ffff:127.0.0.1"):
        assert not guardlib.token_required(host), host
        assert guardlib.exposure_warning(host, None) is None
    for host in ("0.0.0.0", "::", "", "192.168.1.20", "10.0.0.1", "myhost.example.org"):
        assert guardlib.token_required(host), host
        assert "reachable from the network" in guardlib.exposure_warning(host, "t")
    assert "no token" in guardlib.exposure_warning("0.0.0.0", None)
    assert guardlib.access_lines("127.0.0.1", 8080, None) == ["http://127.0.0.1:8080"]
    assert guardlib.access_lines("192.168.1.20", 8080, "abc") == [
        "http://192.168.1.20:8080/?token=abc"
    ]
    lines = guardlib.access_lines("0.0.0.0", 8080, "abc")
    assert lines[-1] == "http://127.0.0.1:8080/?token=abc" and len(lines) == 2


def test_the_number_of_connections_is_bounded():
    with serving("one_ball", limits=guardlib.Limits(clients=2)) as served:
        a, b = served.client(), served.client()
        try:
            assert _no_session(f"ws://127.0.0.1:{served.port}") == 503
        finally:
            a.close()
            b.close()
        wait_for(lambda: not served.server._websock_server._live_connections)
        again = served.client()  # room again
        wait_for(lambda: served.server.get_clients())
        again.close()


def test_serve_with_a_token_prints_the_url_to_open():
    """``serve`` forced to a token on 127.0.0.1: the URL it prints opens the page."""
    port = free_port()
    code = (
        "from engine import presets; from webapp import serve; raise SystemExit(serve("
        f"presets.load('one_ball'), host='127.0.0.1', port={port}, require_token=True))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        lines = []
        for line in proc.stdout:  # the first lines come within seconds
            lines.append(line)
            if "dashboard at" in line:
                break
        url = lines[-1].split("dashboard at ", 1)[1].split()[0]
        assert url.startswith(f"http://127.0.0.1:{port}/?token=")
        assert _http_get(port, url.split(str(port), 1)[1])[0] == 302
        assert _http_get(port, "/")[0] == 403
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


# -- 4. uploads are bounded ----------------------------------------------------------------------


def _start_upload(client: Client, button: str, *, size: int, parts: int) -> str:
    transfer = str(uuidlib.uuid4())
    client.send(
        _messages.FileTransferStartUpload(
            source_component_uuid=button,
            transfer_uuid=transfer,
            filename="p.json",
            mime_type="application/json",
            part_count=parts,
            size_bytes=size,
        )
    )
    return transfer


def test_uploads_that_never_complete_are_bounded_and_dropped_in_time(preset_dir, caplog):
    limits = guardlib.Limits(upload_timeout_s=1.5)
    with serving("one_ball", preset_dir=preset_dir, limits=limits) as served:
        client = served.client()
        try:
            button = client.one(label="Upload JSON").uuid
            viser_buffers = served.server.gui._current_file_upload_states
            for _ in range(10):  # announce 2 parts, send 1: it would wait forever
                transfer = _start_upload(client, button, size=2 * 100_000, parts=2)
                client.send(_messages.FileTransferPart(button, transfer, 0, b" " * 100_000))
            _sync(served, client)
            assert len(viser_buffers) <= limits.uploads_per_client
            assert served.guard.uploads_in_flight <= limits.uploads_per_client
            assert any("upload refused" in m for m in served.dashboard.messages)
            wait_for(lambda: not viser_buffers and not served.guard.uploads_in_flight, timeout=5)
            assert any("parts after 1.5 s" in line for line in _guard_lines(caplog))
            # and a good upload goes through afterwards
            client.upload(button, "two.json", (preset_dir / "two_balls.json").read_bytes())
            wait_for(lambda: served.runner.params.balls.count == 2)
        finally:
            client.close()


def test_an_upload_above_the_size_limit_is_refused(served, client, preset_dir):
    text = (preset_dir / "two_balls.json").read_text()
    big = (text + " " * (2 << 20)).encode()  # a valid preset, padded to 2 MB
    before = served.runner.params
    client.upload(client.one(label="Upload JSON").uuid, "big.json", big)
    _sync(served, client)
    wait_for(lambda: served.dashboard.messages)
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before
    assert "upload refused" in served.dashboard.messages[0]
    assert not served.server.gui._current_file_upload_states


def test_upload_parts_must_match_what_was_announced(served, client, caplog):
    button = client.one(label="Upload JSON").uuid
    viser_buffers = served.server.gui._current_file_upload_states
    transfer = _start_upload(client, button, size=10, parts=1)
    client.send(_messages.FileTransferPart(button, transfer, 0, b"x" * 1000))  # too big
    client.send(_messages.FileTransferPart(button, str(uuidlib.uuid4()), 0, b"{}"))  # unknown
    _start_upload(client, button, size=100, parts=10_000)  # too many parts
    wait_for(lambda: len(_guard_lines(caplog)) >= 3)
    wait_for(lambda: not viser_buffers)
    assert client.open


# -- 5. values fit their control, checked on the server ------------------------------------------


def test_the_speed_slider_takes_only_its_range_and_every_tab_shows_the_engines(served, client):
    other = served.client()
    try:
        speed, other_speed = client.one(label="speed"), other.one(label="speed")
        for value in (0.01, 100.0):
            client.set_value(speed.uuid, value)
            _sync(served, client)
            assert served.runner.status().speed == 1.0
            assert served.dashboard.speed.value == 1.0
            wait_for(lambda: client.value_of(speed.uuid) == 1.0)  # put back, in every tab
            assert other.value_of(other_speed.uuid) == 1.0
        # each refusal reported once, to the tab that sent it
        refusals = [n for n in client.notifications if n["color"] == "red"]
        assert len(refusals) == 1  # the second came within the same two seconds
        assert "speed" in refusals[0]["body"] and not other.notifications
        client.set_value(speed.uuid, 2.0)  # within range: taken
        wait_for(lambda: served.runner.status().speed == 2.0)
        wait_for(lambda: other.value_of(other_speed.uuid) == 2.0)
    finally:
        other.close()


def test_an_integer_control_refuses_a_fraction_instead_of_truncating_it(served, client):
    ticks = client.one(label="ticks per step")
    client.set_value(ticks.uuid, 2.5)
    _sync(served, client)
    assert served.dashboard.step_ticks.value == 1  # not 2
    wait_for(lambda: client.value_of(ticks.uuid) == 1)
    assert any("expected an integer" in m for m in served.dashboard.messages)
    client.set_value(ticks.uuid, 3.0)  # an integral number is an integer
    wait_for(lambda: served.dashboard.step_ticks.value == 3)


@pytest.mark.parametrize(
    ("hint", "value", "why"),
    [
        ("controller.k1:", math.nan, "finite"),
        ("controller.k1:", math.inf, "finite"),
        ("controller.k1:", "40", "expected a number"),
        ("controller.k1:", True, "expected a number"),
        ("controller.w1:", 1e7, "above the maximum"),
        ("controller.solver:", "cplex", "not one of its options"),
        ("planner.left.0.position:", [0.5, 0.2], "expected 3 numbers"),
        ("planner.left.0.position:", [0.5, 0.2, 9.0], "above the maximum"),
        ("planner.left.0.position:", [0.5, math.nan, 0.5], "finite"),
        ("controller.joint_weights:", 100.0, "above the maximum"),
        ("(applies on reset) robot.left.base_link:", "x" * 1000, "1000 characters"),
        ("balls.count:", 2.5, "expected an integer"),
    ],
)
def test_a_value_that_does_not_fit_its_control_is_refused(served, client, hint, value, why):
    control = client.find(hint_starts=hint)[0]
    shown = client.value_of(control.uuid)
    before = served.runner.params
    client.set_value(control.uuid, value)
    wait_for(lambda: any("refused" in m and why in m for m in served.dashboard.messages))
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before
    wait_for(lambda: client.value_of(control.uuid) == shown)  # sent back as it was


def test_a_checkbox_takes_only_a_bool(served, client):
    trails = client.one(label="trails")
    client.set_value(trails.uuid, "no")
    wait_for(lambda: any("expected true or false" in m for m in served.dashboard.messages))
    assert served.dashboard.scene.show_trails is True


def test_a_urdf_from_the_dashboard_must_lie_in_an_allowed_directory(served, client):
    urdf = client.one(hint_starts="(applies on reset) robot.left.urdf:")
    before = served.runner.params
    for value in ("/etc/passwd", "../../etc/passwd"):
        client.set_value(urdf.uuid, value)
        wait_for(lambda v=value: client.value_of(urdf.uuid) != v)
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before
    refusals = [m for m in served.dashboard.messages if "refused" in m]
    assert len(refusals) == 2 and all("outside the allowed directories" in m for m in refusals)
    assert not any("could not build" in m or "root:" in m for m in served.dashboard.messages)


def test_gizmo_poses_must_be_finite_bounded_and_unit(served, client, caplog):
    name = "/impact_gizmos/left_1"
    wait_for(lambda: name in client.scene)
    point = served.runner.params.planner.left[1]
    unit = (1.0, 0.0, 0.0, 0.0)
    for wxyz, position in [
        (unit, (math.nan, 0.2, 0.5)),
        (unit, (0.5, 0.2, 5.0)),  # outside planner.*.position's range (±2 m)
        ((3.0, 0.0, 0.0, 0.0), point.position),
        ((math.inf, 0.0, 0.0, 0.0), point.position),
    ]:
        client.send(_messages.TransformControlsUpdateMessage(name, wxyz, position))
    client.send(_messages.TransformControlsUpdateMessage("/nothing", unit, (0, 0, 0)))
    _sync(served, client)
    assert served.runner.params.planner.left[1] == point
    assert client.open
    assert len(_guard_lines(caplog)) == 4  # a gizmo that is not there: dropped quietly
    assert any("refused: gizmo" in m for m in served.dashboard.messages)


def test_a_camera_message_must_be_finite(served, client, caplog):
    camera = dict(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(2.0, 0.0, 1.0),
        fov=math.nan,
        near=0.01,
        far=100.0,
        image_height=720,
        image_width=1280,
        look_at=(0.5, 0.0, 0.5),
        up_direction=(0.0, 0.0, 1.0),
    )
    client.send(_messages.ViewerCameraMessage(**camera))
    client.send(_messages.ViewerCameraMessage(**{**camera, "fov": 1.0, "image_width": -5}))
    wait_for(lambda: len(_guard_lines(caplog)) >= 2)
    assert all("ViewerCameraMessage" in line for line in _guard_lines(caplog))
    assert client.open


# -- 6. a tree that does not fit is refused whole; the controls show a tree whole --------------


def _tree_with_eight_joint_weights(params: Params) -> dict:
    data = to_dict(params)
    data["controller"]["k1"] = 77.0
    data["controller"]["joint_weights"] = [0.02] * 8
    return data


def test_the_controls_show_a_tree_of_another_shape_whole(served, client):
    """The view never half-writes a tree: a list of another length gets new inputs."""
    odd = loads(json.dumps(_tree_with_eight_joint_weights(served.runner.params)))
    served.dashboard.controls.show(odd)
    wait_for(lambda: len(client.find(hint_starts="controller.joint_weights:")) == 8)
    k1 = client.one(hint_starts="controller.k1:")
    wait_for(lambda: client.value_of(k1.uuid) == 77.0)
    served.dashboard.controls.show(served.runner.params)  # and back
    wait_for(lambda: len(client.find(hint_starts="controller.joint_weights:")) == 7)


def test_an_upload_that_does_not_fit_the_robot_changes_neither_engine_nor_controls(served, client):
    before, version = served.runner.params, served.runner.version
    text = json.dumps(_tree_with_eight_joint_weights(before))
    client.upload(client.one(label="Upload JSON").uuid, "eight.json", text.encode())
    wait_for(lambda: served.dashboard.messages)
    served.dashboard.edits.wait_idle()
    assert "refused" in served.dashboard.messages[-1]
    assert served.runner.params == before and served.runner.version == version
    assert any("joint_weights" in m for m in served.dashboard.messages)
    assert not any("zip()" in m for m in served.dashboard.messages)
    assert len(client.find(hint_starts="controller.joint_weights:")) == 7
    assert client.value_of(client.one(hint_starts="controller.k1:").uuid) == 40.0


def test_an_upload_the_dashboard_refuses_changes_neither_engine_nor_controls(served, client):
    data = to_dict(served.runner.params)
    data["controller"]["k1"] = 77.0
    data["robot"]["left"]["urdf"] = "/etc/passwd"
    before, version = served.runner.params, served.runner.version
    client.upload(client.one(label="Upload JSON").uuid, "x.json", json.dumps(data).encode())
    wait_for(lambda: any("refused" in m for m in served.dashboard.messages))
    served.dashboard.edits.wait_idle()
    assert served.runner.params == before and served.runner.version == version
    assert "robot.left.urdf" in served.dashboard.messages[-1]
    assert client.value_of(client.one(hint_starts="controller.k1:").uuid) == 40.0


# -- 7. malformed frames: one line each, no traceback, the connection lives on ------------------


def test_malformed_frames_give_one_line_each_and_no_traceback(served, client, capfd, caplog):
    caplog.set_level(logging.WARNING)
    k1 = client.one(hint_starts="controller.k1:").uuid
    garbage = [
        b"\x00\x01garbage",
        "a text frame",
        b"\x93\x01\x02\x03",  # msgpack [1, 2, 3]
        {"type": "NoSuchMessage"},
        {"type": "GuiUpdateMessage", "uuid": k1, "updates": [1, 2]},
        {"type": "GuiUpdateMessage", "uuid": k1, "updates": {"value": 1}, "extra": 1},
        {"type": "GuiUpdateMessage", "uuid": k1},
        {"type": "FileTransferPart", "source_component_uuid": 1},
    ]
    for _ in range(4):
        for frame in garbage:
            if isinstance(frame, dict):
                client.send_dict(frame)
            else:
                client.send_raw(frame)
    client.set_value(k1, 45.0)  # the connection still works
    wait_for(lambda: served.runner.params.controller.k1 == 45.0)
    assert served.guard.dropped == 4 * len(garbage)
    lines = _guard_lines(caplog)
    assert len(lines) < served.guard.dropped  # rate-limited ...
    assert len(lines) >= served.guard.limits.log_burst  # ... after a burst of one line each
    assert all("\n" not in line for line in lines)
    assert not [r for r in caplog.records if r.exc_info]
    assert "Traceback" not in capfd.readouterr().err


def test_a_frame_above_the_size_limit_closes_only_that_connection(served, client):
    other = served.client()
    try:
        other.send_raw(b"\x00" * (served.guard.limits.frame_bytes + 1))
        wait_for(lambda: not other.open)
        k1 = client.one(hint_starts="controller.k1:").uuid
        client.set_value(k1, 44.0)
        wait_for(lambda: served.runner.params.controller.k1 == 44.0)
    finally:
        other.close()


def test_nothing_but_the_camera_is_taken_before_the_camera(served, caplog):
    """viser would set a control's state for a tab that has not sent its camera yet, and run
    none of its callbacks: the engine and the controls would disagree."""
    c = Client(f"ws://127.0.0.1:{served.port}", camera=False)
    try:
        wait_for(lambda: c.replayed)
        speed = c.one(label="speed").uuid
        c.set_value(speed, 2.0)
        wait_for(lambda: any("before the viewer's camera" in x for x in _guard_lines(caplog)))
        assert served.dashboard.speed.value == 1.0
    finally:
        c.close()


def test_the_log_is_rate_limited():
    records: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    logger = logging.getLogger("tests.rate_limited")
    logger.addHandler(Keep())
    logger.propagate = False
    log = guardlib.RateLimitedLog(logger, burst=3, per_s=2.0)
    for i in range(10):
        log(f"line {i}")
    assert records == ["line 0", "line 1", "line 2"]
    time.sleep(0.6)
    log("later")
    assert records[-1] == "later (7 similar lines left out)"


def test_the_preset_and_its_json_round_trip_under_the_guard(served, client, preset_dir):
    """A save, and a load by name, still work with every check in place."""
    client.set_value(client.one(label="save as").uuid, "guarded")
    client.click(client.one(label="Save").uuid)
    wait_for((preset_dir / "guarded.json").exists)
    assert (preset_dir / "guarded.json").read_text() == to_json(served.runner.params)
    dropdown = client.one(label="preset")
    wait_for(lambda: "guarded" in client.gui[dropdown.uuid].props["options"])
    client.set_value(dropdown.uuid, "two_balls")
    client.click(client.one(label="Load").uuid)
    wait_for(lambda: served.runner.params.balls.count == 2)
