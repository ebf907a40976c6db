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
import re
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


def _launch(p, executable: str, tmp_path: Path):
    return p.chromium.launch_persistent_context(
        str(tmp_path / "profile"),  # a fresh profile
        executable_path=executable,
        headless=True,
        args=CHROMIUM_FLAGS,
        viewport={"width": 1280, "height": 800},
    )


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
            label = page.locator("label", has_text=re.compile(r"^k1$"))
            slider = page.locator(f"[id='{label.get_attribute('for')}']")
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
