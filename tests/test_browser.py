"""The dashboard in a real browser: Python Playwright driving Debian's Chromium.

``playwright install`` cannot download browsers here, so the test uses the system Chromium
(``/usr/bin/chromium`` or ``chromium`` on PATH). Where none is installed it is skipped with
the reason, except under CI (``CI=true``), where it must run and so fails instead. The
dashboard runs behind its guard (Origin check on), and once with a token.
"""

from __future__ import annotations

import contextlib
import http.server
import io
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest_web import serving, wait_for

CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

pytestmark = pytest.mark.browser


def _chromium() -> str:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).is_file():
            return candidate
    reason = "Debian's chromium is not installed (apt-get install chromium; .ci/run does it)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}: under CI the browser test must run")
    pytest.skip(reason)


def _ball_poses(page) -> dict[str, list[float]]:
    """Positions of the visible balls, as the browser's scene holds them."""
    return page.evaluate(
        """() => {
            const out = {};
            const tree = window.__viserSceneTree.getState();
            const poses = window.__viserMutable.nodePoseData;
            for (const name of Object.keys(tree)) {
                if (name.startsWith('/balls/') && tree[name].visibility && poses[name])
                    out[name] = poses[name].position;
            }
            return out;
        }"""
    )


def _playwright():
    executable = _chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:  # pragma: no cover - it is a test dependency
        if os.environ.get("CI") == "true":
            raise
        pytest.skip("the playwright Python package is not installed")
    return executable, sync_playwright


def _launch(p, executable: str, tmp_path: Path, size: tuple[int, int] = (1280, 800)):
    return p.chromium.launch_persistent_context(
        str(tmp_path / "profile"),  # a fresh profile
        executable_path=executable,
        headless=True,
        args=CHROMIUM_FLAGS,
        viewport={"width": size[0], "height": size[1]},
    )


def _field(page, label: str):
    """The input of the control whose label starts with ``label``."""
    start = f"starts-with(normalize-space(), '{label}')"
    return page.locator(f"xpath=//label[{start}]/ancestor::div[.//input][1]//input").first


def _type(page, field, text: str) -> None:
    """Type like a person (one key every 80 ms: viser's client sends at most one message per
    50 ms and keeps only the latest), without pressing Enter."""
    field.click()
    field.press("Control+a")
    field.press("Backspace")
    field.press_sequentially(text, delay=80)
    time.sleep(0.15)


def _screen_points(page, points: dict[str, list[float]]) -> dict[str, list[float]]:
    """Where world points (z up, metres) appear on the page (CSS px), through the browser's
    own camera and the scene's root transform."""
    return page.evaluate(
        """(points) => {
            const m = window.__viserMutable, cam = m.camera;
            const rect = m.canvas.getBoundingClientRect();
            cam.updateMatrixWorld();
            const root = m.nodeRefFromName["/balls"];  // a frame at the world's origin
            root.updateWorldMatrix(true, false);
            const R = root.matrixWorld.elements;
            const V = cam.matrixWorldInverse.elements, P = cam.projectionMatrix.elements;
            const mul = (M, v) => [0, 1, 2, 3].map((r) =>
                M[r] * v[0] + M[4 + r] * v[1] + M[8 + r] * v[2] + M[12 + r] * v[3]);
            const out = {};
            for (const [name, p] of Object.entries(points)) {
                const c = mul(P, mul(V, mul(R, [p[0], p[1], p[2], 1])));
                out[name] = [rect.left + (c[0] / c[3] + 1) / 2 * rect.width,
                             rect.top + (1 - c[1] / c[3]) / 2 * rect.height];
            }
            return out;
        }""",
        points,
    )


def _close_webgl_note(page) -> None:
    """Dismiss the client's "software WebGL" notice (it is true here, and covers the view)."""
    note = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    with contextlib.suppress(Exception):
        note.wait_for(timeout=5000)
        note.locator("button").first.evaluate("b => b.click()")


@contextlib.contextmanager
def _page_server():
    """Another origin on this machine: an HTTP server of one blank page (its URL)."""

    class Blank(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(b"<p>another page</p>")

        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Blank)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        thread.join(timeout=5)


def test_the_dashboard_works_in_chromium(tmp_path):
    executable, sync_playwright = _playwright()
    from PIL import Image

    with serving("one_ball") as served, _page_server() as other_origin, sync_playwright() as p:
        context = _launch(p, executable, tmp_path)
        try:
            page = context.new_page()
            page.goto(served.url)

            # the page connects, and its canvas renders the scene
            page.get_by_role("button", name="Pause").wait_for(timeout=30_000)
            canvas = page.locator("canvas").first
            canvas.wait_for(timeout=30_000)
            wait_for(lambda: _ball_poses(page), timeout=30)
            image = np.asarray(Image.open(io.BytesIO(canvas.screenshot())).convert("RGB"))
            colours = np.unique(image.reshape(-1, 3) // 8, axis=0)
            assert len(colours) > 50, "the 3D canvas looks blank"

            # the balls move while the engine runs ...
            before = _ball_poses(page)
            wait_for(lambda: _ball_poses(page) != before, timeout=10)

            # ... and stop when paused
            page.get_by_role("button", name="Pause").click()
            wait_for(lambda: served.runner.status().state == "paused")
            page.get_by_role("button", name="Resume").wait_for(timeout=10_000)
            time.sleep(0.3)  # the last frames in flight
            frozen = _ball_poses(page)
            t = served.runner.status().sim_time
            time.sleep(0.8)
            assert _ball_poses(page) == frozen
            assert served.runner.status().sim_time == t

            # a slider moves the engine's parameter
            page.get_by_role("tab", name="Tuning").click()
            uuid = served.dashboard.controls.controls["controller.k1"].slider._impl.uuid
            slider = page.locator(f"[id='{uuid}']")
            thumb = slider.get_by_role("slider")
            assert float(thumb.get_attribute("aria-valuenow")) == 40.0
            box = thumb.bounding_box()
            assert box is not None
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x + 25, y, steps=5)
            page.mouse.up()
            shown = float(thumb.get_attribute("aria-valuenow"))
            assert shown > 40.0
            wait_for(lambda: served.runner.params.controller.k1 == shown)

            page.get_by_role("tab", name="Run").click()
            page.get_by_role("button", name="Resume").click()
            wait_for(lambda: served.runner.status().state == "running")
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 10_000
            assert served.guard.dropped == 0  # the page sends only what the guard lets through

            # a page of another origin gets no session (Chromium sends its Origin); one on
            # this machine, as a public one is already stopped by Chromium itself
            evil = context.new_page()
            evil.goto(other_origin)
            refused = served.guard.refused_connections
            outcome = evil.evaluate(
                """(url) => new Promise((done) => {
                    const ws = new WebSocket(url, ["viser-v1.1.1"]);
                    ws.onopen = () => done("open");
                    ws.onerror = () => done("refused");
                })""",
                f"ws://127.0.0.1:{served.port}/",
            )
            assert outcome == "refused"
            assert served.guard.refused_connections == refused + 1
        finally:
            context.close()


def test_the_dashboard_opens_with_its_token_in_chromium(tmp_path):
    executable, sync_playwright = _playwright()
    with serving("one_ball", require_token=True) as served, sync_playwright() as p:
        context = _launch(p, executable, tmp_path)
        try:
            page = context.new_page()
            home = f"http://127.0.0.1:{served.port}/"
            response = page.goto(home)
            assert response is not None and response.status == 403
            assert "token" in page.content()
            page.goto(served.url)  # the URL `juggle serve` prints, with ?token=
            assert page.url == home  # the token left the address bar for a cookie
            pause = page.get_by_role("button", name="Pause")
            pause.wait_for(timeout=30_000)
            pause.click()
            wait_for(lambda: served.runner.status().state == "paused")
            page.reload()  # the cookie keeps it open
            page.get_by_role("button", name="Resume").wait_for(timeout=30_000)
            assert served.guard.dropped == 0
        finally:
            context.close()


def test_typing_a_value_acts_only_on_enter_and_it_can_be_reset_and_undone(tmp_path):
    """The typing case of the issue: "45" never sets 4, "5000" is refused and leaves 45, "1e5"
    is 100000, letters are refused; then a reset to the preset's value, and undo."""
    executable, sync_playwright = _playwright()
    with serving("one_ball") as served, sync_playwright() as p:
        context = _launch(p, executable, tmp_path)
        try:
            page = context.new_page()
            page.goto(served.url)
            page.get_by_role("button", name="Pause").wait_for(timeout=30_000)
            page.get_by_role("tab", name="Tuning").click()
            k1 = _field(page, "k₁ (position)")
            k1.wait_for(timeout=30_000)
            runner = served.runner
            # this test is about Enter and leaving the field: no commit after a pause (a slow
            # machine can take seconds between two keys of a test)
            served.dashboard.drafts.idle_s = 600.0
            _type(page, k1, "4")
            wait_for(lambda: served.dashboard.drafts.pending())
            k1.press_sequentially("5", delay=80)
            time.sleep(0.15)
            wait_for(lambda: "45" in served.dashboard.drafts.pending().values())
            assert runner.params.controller.k1 == 40.0  # typed, not applied
            k1.press("Enter")
            wait_for(lambda: runner.params.controller.k1 == 45.0)
            _type(page, k1, "5000")
            k1.press("Enter")
            wait_for(lambda: k1.input_value() == "45")  # refused: the engine's value is back
            assert runner.params.controller.k1 == 45.0
            assert any("5000" in m and "maximum" in m for m in served.dashboard.messages)
            _type(page, k1, "abc")
            k1.press("Enter")
            wait_for(lambda: k1.input_value() == "45")
            w1 = _field(page, "w₁")
            _type(page, w1, "1e5")
            w1.press("Enter")
            wait_for(lambda: runner.params.controller.w1 == 1e5)
            wait_for(lambda: w1.input_value() == "100000")
            # leaving the field (turning the 3D view) commits it too
            _type(page, k1, "50")
            box = page.locator("canvas").first.bounding_box()
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.down()
            page.mouse.move(box["x"] + box["width"] / 2 + 40, box["y"] + box["height"] / 2, steps=4)
            page.mouse.up()
            wait_for(lambda: runner.params.controller.k1 == 50.0)
            # the change is listed, with a reset to the preset's value
            page.get_by_text("changed from the preset (2)").click()
            page.get_by_role("button", name="↺ k₁ (position) → 40").click()
            wait_for(lambda: runner.params.controller.k1 == 40.0)
            wait_for(lambda: k1.input_value() == "40")
            page.get_by_role("button", name="↶ Undo").click()  # the reset undone
            wait_for(lambda: runner.params.controller.k1 == 50.0)
            wait_for(lambda: k1.input_value() == "50")
            assert served.guard.dropped == 0
        finally:
            context.close()


def test_the_replay_slider_moves_the_balls_and_the_layout_fits_1280x720(tmp_path):
    executable, sync_playwright = _playwright()
    with serving("one_ball") as served, sync_playwright() as p:
        context = _launch(p, executable, tmp_path, size=(1280, 720))
        try:
            page = context.new_page()
            page.goto(served.url)
            page.get_by_role("button", name="Pause").wait_for(timeout=30_000)
            _close_webgl_note(page)
            wait_for(lambda: served.runner.status().sim_time > 2.5, timeout=30)
            page.get_by_role("button", name="Pause").click()
            wait_for(lambda: served.runner.status().state == "paused")
            time.sleep(0.5)
            live = _ball_poses(page)
            assert live
            # scrub back: the balls are drawn where they were then
            uuid = served.dashboard.timeline._impl.uuid
            track = page.locator(f"[id='{uuid}']").bounding_box()
            page.mouse.click(track["x"] + track["width"] * 0.3, track["y"] + track["height"] / 2)
            wait_for(lambda: served.dashboard.replay_t is not None)
            wait_for(lambda: _ball_poses(page) != live)
            t = served.dashboard.replay_t
            frame = served.dashboard.replay.at(t)
            shown = _ball_poses(page)
            first = frame.balls[np.flatnonzero(frame.active)[0]]
            assert min(np.linalg.norm(np.subtract(v, first)) for v in shown.values()) < 1e-3
            page.get_by_role("button", name="Live").click()
            wait_for(lambda: _ball_poses(page) == live)
            # at 1280×720: both rackets in the 3D view, beside the panels; the status whole
            time.sleep(1.0)  # the camera framed for this window
            arms = served.runner.snapshot().arms
            rackets = _screen_points(
                page,
                {
                    side: list(map(float, a.reference))
                    for side, a in zip(("left", "right"), arms, strict=True)
                },
            )
            canvas = page.locator("canvas").first.bounding_box()
            status = page.get_by_text("sim time").first.bounding_box()
            table = page.locator("table", has_text="sim time").first.bounding_box()
            assert len(rackets) == 2
            for x, y in rackets.values():
                assert canvas["x"] + 10 < x < canvas["x"] + canvas["width"] - 10
                assert canvas["y"] + 10 < y < canvas["y"] + canvas["height"] - 10
            assert canvas["width"] >= 500  # the panels are docked beside the view, not over it
            assert (
                table["y"] + table["height"] <= 720 and status["x"] >= canvas["x"] + canvas["width"]
            )
            left, right = rackets["left"], rackets["right"]
            assert left[0] < right[0]  # left on the left
            shot = tmp_path / "dashboard_1280.png"
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 10_000
            assert served.guard.dropped == 0
        finally:
            context.close()
