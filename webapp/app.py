"""The dashboard: ``serve()``, the GUI's wiring and the update loop.

    serve(params, host=..., port=...)   blocks until Ctrl-C

The engine runs in its own thread (:class:`engine.runner.Runner`). What a client may send
at all is decided before viser sees it (:mod:`webapp.guard`). GUI callbacks only record
what the user asked (:class:`webapp.edits.Edits` applies it in order); one update loop
thread draws each new snapshot inside ``server.atomic()`` (about 40 a second, never more
than 60) and refreshes the status and plots a few times a second. Every browser tab sees
the same server-side GUI and scene, so a change made in one shows in all.
"""

from __future__ import annotations

import errno
import re
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import viser

from engine import presets
from engine.files import FileAccess
from engine.params import Params, field_meta, loads, to_json
from engine.runner import Runner
from engine.snapshot import Snapshot, Status

from .controls import ParamControls
from .edits import Edits
from .guard import (
    Guard,
    access_lines,
    exposure_warning,
)
from .guard import install as install_guard
from .home import add_home_button
from .plots import Plots
from .scene import SHADOWS, ImpactGizmos, SceneView
from .studies import StudiesTab

SNAPSHOT_HZ = 45.0
"""snapshots the engine takes per second (each is drawn once)"""
MAX_FPS = 60.0
"""at most this many scene updates per second"""
POLL_S = 0.003
"""how often to look for a snapshot once one is due [s]"""
IDLE_POLL_S = 0.1
"""how often to look while nobody is connected (plots still sample) [s]"""
CAMERA_POSITION = (1.45, 0.55, 1.05)
CAMERA_LOOK_AT = (0.35, 0.22, 0.6)
"""in front of the robot, a little to the right: the rackets, the throws and their apex"""
STATUS_PERIOD_S = 0.25
PLOT_PERIOD_S = 0.5


class PortInUse(RuntimeError):
    """The dashboard cannot listen where it was asked to (the message says why)."""


def check_port(host: str, port: int) -> None:
    """Raise :class:`PortInUse` unless ``host:port`` can be bound now."""
    if not 0 < port < 65536:
        raise PortInUse(f"port {port} is not a valid TCP port (1–65535)")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                why = f"port {port} is in use on {host}: stop the other server or choose "
                why += "another port with --port"
            elif e.errno == errno.EACCES:
                why = f"port {port} needs privileges to listen on: choose one above 1023"
            elif e.errno == errno.EADDRNOTAVAIL:
                why = f"{host} is not an address of this machine: use --host 127.0.0.1"
            else:
                why = f"cannot listen on {host}:{port}: {e.strerror or e}"
            raise PortInUse(why) from None


def md_escape(text: str) -> str:
    """``text`` shown literally in viser's markdown (no markup, no HTML)."""
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return re.sub(r"([\\`*_{}\[\]#|~])", r"\\\1", text)


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


class Dashboard:
    """The GUI and scene of one viser server for one runner.

    Build it before ``runner.start()`` (it reads the world's shapes once), then
    :meth:`start`; :meth:`stop` ends the update loop and the edit worker (not the runner).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        runner: Runner,
        *,
        preset: str | None = None,
        preset_dir: Path | None = None,
        guard: Guard | None = None,
    ) -> None:
        self.server = server
        self.runner = runner
        self.preset_dir = presets.PRESET_DIR if preset_dir is None else Path(preset_dir)
        self.edits = Edits(runner, self._report)
        self.guard = guard
        self._stop = threading.Event()
        self._sync = threading.RLock()
        self._thread: threading.Thread | None = None
        self.frames_drawn = 0
        """scene updates sent so far"""
        self.messages: list[str] = []
        """every message shown to users, oldest first (for tests and logs)"""

        server.gui.configure_theme(
            control_width="large",
            show_share_button=False,
            dark_mode=False,
            brand_color=(51, 115, 230),
        )
        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(enabled=True, cast_shadow=SHADOWS)
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT

        @server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            # the initial camera alone sometimes loses a race in the client; say it again
            client.camera.position = CAMERA_POSITION
            client.camera.look_at = CAMERA_LOOK_AT

        first = runner.snapshot()
        if first is None:
            raise RuntimeError("the runner has no snapshot yet (its simulation failed to start?)")
        self.scene = SceneView(server, first.shapes, first)
        self._world_version = first.world_version
        self.gizmos = ImpactGizmos(server, self.edits)
        self.gizmos.build(runner.params)
        if guard is not None:
            guard.report = self._report_refusal
            guard.describe = self._describe
            meta = field_meta("planner.left.0.position")  # the gizmos' range: the tree's
            if meta.lo is not None and meta.hi is not None:
                guard.position_bounds["/impact_gizmos/"] = (meta.lo, meta.hi)

        gui = server.gui
        self.message = gui.add_markdown("Connected.")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Run", viser.Icon.PLAYER_PLAY):
            self._build_run()
        with tabs.add_tab("Tuning", viser.Icon.ADJUSTMENTS) as tuning:
            pass
        self.controls = ParamControls(
            server,
            self.edits,
            parent=tuning,
            extras={"robot": lambda: add_home_button(server, runner, self.edits, self._report)},
        )
        self.controls.build(runner.params)
        with tabs.add_tab("Presets", viser.Icon.FILE_DOWNLOAD):
            self._build_presets(preset)
        with tabs.add_tab("Studies", viser.Icon.CHART_DOTS):
            self.studies = StudiesTab(
                server,
                runner,
                self.edits,
                self._report,
                preset_dir=self.preset_dir,
                preset_list=self.preset_list,
            )
        self.plot_panel = gui.add_panel()
        with self.plot_panel.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = Plots(server)
        self.plot_panel.dock_left()
        self.plot_panel.set_width(330)
        runner.listeners.append(self._on_params)
        self._robot_notes(first)

    # -- GUI -----------------------------------------------------------------------------------

    def _build_run(self) -> None:
        gui, runner, edits = self.server.gui, self.runner, self.edits
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT)
        self.step_ticks = gui.add_number(
            "ticks per step",
            1,
            min=1,
            max=5000,
            step=1,
            hint="world ticks (world.dt_s each) that one press of Step advances (it pauses first)",
        )
        reset = gui.add_button("Reset", icon=viser.Icon.REFRESH)
        launch = gui.add_button("Launch a ball", icon=viser.Icon.BALL_TENNIS)
        drop = gui.add_button("Drop all", icon=viser.Icon.ARROW_DOWN)
        self.speed = gui.add_slider(
            "speed",
            min=0.05,
            max=4.0,
            step=0.05,
            initial_value=1.0,
            hint="simulated seconds per wall-clock second",
        )
        with gui.add_folder("View"):
            paths = gui.add_checkbox(
                "parabolas and plans",
                True,
                hint="predicted parabola of each tracked ball up to its next impact, the "
                "planned throw (dashed), the planned intercept and racket normal",
            )
            trails = gui.add_checkbox("trails", True, hint="a short trail behind each ball")
            gizmos = gui.add_checkbox(
                "impact-point gizmos",
                True,
                hint="drag a nominal impact point b (or turn its direction n) to change it",
            )
        self.status = gui.add_markdown("")

        def toggle() -> None:  # decided when applied, after any earlier request
            if runner.status().state == "running":
                runner.pause()
            else:
                runner.resume()

        @self.pause_button.on_click
        def _(event: Any) -> None:
            edits.call(toggle, client=event.client)

        @step.on_click
        def _(event: Any) -> None:
            def do() -> None:
                runner.pause()
                runner.step_once(int(self.step_ticks.value))

            edits.call(do, client=event.client)

        @reset.on_click
        def _(event: Any) -> None:
            edits.call(self._reset, client=event.client)

        @launch.on_click
        def _(event: Any) -> None:
            edits.call(runner.launch_ball, client=event.client)

        @drop.on_click
        def _(event: Any) -> None:
            edits.call(runner.drop_all, client=event.client)

        @self.speed.on_update
        def _(event: Any) -> None:
            if event.client is not None:
                value = float(self.speed.value)
                edits.call(lambda: runner.set_speed(value), client=event.client)

        @paths.on_update
        def _(_: Any) -> None:
            self.scene.show_paths = bool(paths.value)

        @trails.on_update
        def _(_: Any) -> None:
            self.scene.show_trails = bool(trails.value)

        @gizmos.on_update
        def _(_: Any) -> None:
            self.gizmos.set_visible(bool(gizmos.value))

    def _build_presets(self, preset: str | None) -> None:
        gui, edits = self.server.gui, self.edits
        names = presets.list_presets(self.preset_dir) or ["(none)"]
        start = preset if preset in names else names[0]
        self.preset_list = gui.add_dropdown(
            "preset", names, initial_value=start, hint="JSON files in presets/"
        )
        load = gui.add_button("Load", icon=viser.Icon.FOLDER_OPEN, hint="load it and reset")
        gui.add_markdown("---")
        self.save_name = gui.add_text(
            "save as",
            f"{start}_tuned" if start != "(none)" else "my_tuning",
            hint="NAME → presets/NAME.json (letters, digits, '_' and '-', at most 64)",
        )
        save = gui.add_button("Save", icon=viser.Icon.DEVICE_FLOPPY)
        download = gui.add_button(
            "Download JSON", icon=viser.Icon.DOWNLOAD, hint="the current tuning as a file"
        )
        upload = gui.add_upload_button(
            "Upload JSON",
            icon=viser.Icon.UPLOAD,
            mime_type="application/json",
            hint="a preset file: validated, then loaded and reset",
        )

        @load.on_click
        def _(event: Any) -> None:
            name = self.preset_list.value
            edits.call(lambda: self._load(name), client=event.client)

        @save.on_click
        def _(event: Any) -> None:
            name = self.save_name.value.strip()
            edits.call(lambda: self._save(name, event.client, overwrite=False), client=event.client)

        @download.on_click
        def _(event: Any) -> None:
            if event.client is None:
                return
            name = self.save_name.value.strip()
            if not presets.NAME_PATTERN.match(name):
                name = "tuning"
            data = to_json(self.runner.params).encode("utf-8")
            event.client.send_file_download(f"{name}.json", data, save_immediately=True)

        @upload.on_upload
        def _(event: Any) -> None:
            f = upload.value
            edits.call(lambda: self._upload(f.name, f.content), client=event.client)

    # -- actions (run in the edit worker, in order) ---------------------------------------------

    def _adopt(self, params: Params, what: str) -> str:
        """Adopt a whole tree, or refuse it before anything changes (``set_params`` raises
        before it adopts anything: a robot file outside the allowed directories, a tree that
        does not fit the robot, ...)."""
        self.runner.set_params(params)
        self._reset()
        return f"{what}: loaded and reset"

    def _load(self, name: str) -> str:
        """A preset of the preset directory, by name only (never a path)."""
        return self._adopt(presets.load_named(name, self.preset_dir), f"preset {name}")

    def _upload(self, filename: str, content: bytes) -> str:
        text = content.decode("utf-8")  # UnicodeDecodeError: refused by Edits
        return self._adopt(loads(text, source=filename or "upload"), f"upload {filename}")

    def _save(self, name: str, client: Any, *, overwrite: bool) -> str | None:
        presets.check_name(name)
        path = self.preset_dir / f"{name}.json"
        if path.exists() and not overwrite:
            if client is None:
                raise FileExistsError(f"preset {name!r} exists")
            self._confirm_overwrite(client, name)
            return None
        presets.save(self.runner.params, name, overwrite=overwrite, directory=self.preset_dir)
        names = presets.list_presets(self.preset_dir)
        with self._sync:
            self.preset_list.options = names
            self.preset_list.value = name
        return f"saved {self.preset_dir.name}/{name}.json"

    def _confirm_overwrite(self, client: Any, name: str) -> None:
        with client.gui.add_modal(f"Overwrite preset {name}?") as modal:
            client.gui.add_markdown(f"`{self.preset_dir.name}/{name}.json` exists. Replace it?")
            yes = client.gui.add_button("Overwrite", color="red")
            no = client.gui.add_button("Cancel")

        @yes.on_click
        def _(_: Any) -> None:
            modal.close()
            self.edits.call(lambda: self._save(name, client, overwrite=True), client=client)

        @no.on_click
        def _(_: Any) -> None:
            modal.close()
            self._report(client, f"kept {self.preset_dir.name}/{name}.json as it was", False)

    def _reset(self) -> None:
        """Reset. A reset that rebuilds the world (reset-only keys changed) shows up as a new
        ``world_version`` in the snapshots; the update loop redraws the shapes then."""
        self.runner.reset()

    # -- reporting and syncing -----------------------------------------------------------------

    def _report(self, client: Any, text: str, error: bool, *, log: bool = True) -> None:
        self.messages.append(text)
        shown = md_escape(text)
        self.message.content = f"**⚠ {shown}**" if error else shown
        if error and log:
            print(f"dashboard: {text}", file=sys.stderr)
        if client is not None and client.client_id in self.server.get_clients():
            client.add_notification(
                title="Refused" if error else "OK",
                body=text,
                auto_close_seconds=6.0,
                color="red" if error else "blue",
                with_close_button=True,
            )

    def _describe(self, handle: Any) -> str | None:
        """The tree's key of a control (for messages about it), if it is one."""
        for control in list(self.controls.controls.values()):
            for i, h in enumerate(control.handles):
                if h is handle:
                    return control.key if len(control.handles) == 1 else f"{control.key}.{i}"
        return None

    def _report_refusal(self, client_id: int, text: str) -> None:
        """The guard refused something this client sent (it has logged it already)."""
        client = self.server.get_clients().get(client_id)
        self._report(client, f"refused: {text}", True, log=False)

    def _robot_notes(self, snap: Snapshot) -> None:
        """Say what loading the (new) robot had to say: held joints, a 6-joint arm."""
        if snap.robot_warnings:
            self._report(None, "robot: " + "; ".join(snap.robot_warnings), False)

    def _on_params(self, params: Params) -> None:
        """Runner listener: every accepted tree reaches every view (and so every tab)."""
        with self._sync:
            self.controls.show(params)
            self.gizmos.show(params)

    # -- the update loop -----------------------------------------------------------------------

    def start(self) -> None:
        if not self.runner.alive:
            self.runner.start()
        self._thread = threading.Thread(target=self._loop, name="webapp-frames", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.studies.stop()
        self.edits.stop()

    def _loop(self) -> None:
        """Draw every new snapshot (at most MAX_FPS a second); status and plots now and then.

        Each wake-up of this thread takes the GIL from the engine thread for a moment, so it
        sleeps until the next snapshot is due rather than polling fast, and only ticks over
        slowly while nobody is connected."""
        last: Snapshot | None = None
        last_draw = last_status = last_plot = 0.0
        snapshot_period = 1.0 / SNAPSHOT_HZ
        while not self._stop.is_set():
            wait = POLL_S
            try:
                now = time.perf_counter()
                watched = bool(self.server.get_clients())
                snap = self.runner.snapshot()
                if snap is not None and snap is not last and now - last_draw >= 1.0 / MAX_FPS:
                    last, last_draw = snap, now
                    self.plots.record(snap)
                    if snap.world_version != self._world_version:  # a rebuilt world
                        with self._sync, self.server.atomic():
                            self.scene.rebuild(snap.shapes, snap)
                        self._world_version = snap.world_version
                        self._robot_notes(snap)
                    if watched:
                        with self._sync, self.server.atomic():
                            self.scene.draw(snap)
                        self.frames_drawn += 1
                    wait = 0.75 * snapshot_period  # the next one is not due before
                if watched and now - last_status >= STATUS_PERIOD_S:
                    last_status = now
                    self._show_status(self.runner.status(), snap)
                if watched and now - last_plot >= PLOT_PERIOD_S:
                    last_plot = now
                    self.plots.push()
                if not watched:
                    wait = IDLE_POLL_S
            except Exception:  # keep drawing; say what went wrong
                print(f"dashboard: update loop error:\n{traceback.format_exc()}", file=sys.stderr)
                wait = 0.5
            self._stop.wait(wait)

    def _show_status(self, st: Status, snap: Snapshot | None) -> None:
        paused = st.state != "running"
        label = "Resume" if paused else "Pause"
        if self.pause_button.label != label:
            self.pause_button.label = label
            self.pause_button.icon = viser.Icon.PLAYER_PLAY if paused else viser.Icon.PLAYER_PAUSE
        rows = [
            ("state", st.state),
            ("sim time", f"{st.sim_time:.2f} s"),
            ("real-time factor", f"{st.real_time_factor:.2f} (speed {st.speed:g})"),
        ]
        if snap is not None:
            left, right = snap.arms[0], snap.arms[1]
            err = snap.last_impact_error_mm
            rows += [
                (
                    "hits",
                    f"{snap.hits} (left {snap.hits_per_arm[0]}, right {snap.hits_per_arm[1]})",
                ),
                ("drops", f"{snap.drops}"),
                ("consecutive hits", f"{snap.consecutive} (best {snap.max_consecutive})"),
                ("QP time", f"left {left.qp_us:.0f} µs, right {right.qp_us:.0f} µs"),
                ("QP failures", f"{snap.qp_failures}"),
                ("last impact error", "–" if err is None else f"{err:.1f} mm"),
                ("pattern flight time", f"{snap.pattern_flight_time:.3f} s"),
            ]
        if st.pending_reset:
            rows.append(("waiting for reset", ", ".join(st.pending_reset)))
        if st.error:
            rows.append(("**engine error**", md_escape(_last_line(st.error))))
        elif snap is not None and snap.warning:
            rows.append(("last warning", md_escape(snap.warning)))
        text = "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)
        if self.status.content != text:
            self.status.content = text


def serve(
    params: Params,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    seed: int = 0,
    preset: str | None = None,
    access: FileAccess | None = None,
    require_token: bool | None = None,
) -> int:
    """Run the engine and the dashboard at http://HOST:PORT until Ctrl-C (exit code).

    ``require_token``: None asks for a token unless ``host`` is a loopback address
    (:func:`webapp.guard.token_required`); the URL to open, with the token, is printed."""
    try:
        check_port(host, port)
    except PortInUse as e:
        print(f"juggle serve: {e}", file=sys.stderr)
        return 1
    runner = Runner(params, seed=seed, access=access, snapshot_hz=SNAPSHOT_HZ)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if server.get_port() != port:  # viser moved to another port: someone took ours meanwhile
        server.stop()
        print(
            f"juggle serve: port {port} is in use on {host}; choose another with --port",
            file=sys.stderr,
        )
        return 1
    guard = install_guard(server, host=host, require_token=require_token)
    dashboard = Dashboard(server, runner, preset=preset, guard=guard)
    dashboard.start()
    warning = exposure_warning(host, guard.token)
    if warning:
        print(f"juggle serve: {warning}", file=sys.stderr, flush=True)
    urls = " or ".join(access_lines(host, port, guard.token))
    print(f"juggle serve: dashboard at {urls} (Ctrl-C to stop)", flush=True)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        print("juggle serve: stopping", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, previous)
        dashboard.stop()
        runner.stop()
        server.stop()
    return 0
