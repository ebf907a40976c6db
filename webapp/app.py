"""The dashboard: ``serve()``, the GUI's wiring and the update loop.

    serve(params, host=..., port=...)   blocks until Ctrl-C

The engine runs in its own thread (:class:`engine.runner.Runner`). What a client may send
at all is decided before viser sees it (:mod:`webapp.guard`). GUI callbacks only record
what the user asked (:class:`webapp.edits.Edits` applies it in order); typed values are
drafts until committed (:mod:`webapp.entry`). One update loop thread draws each new
snapshot inside ``server.atomic()`` (about 45 a second, never more than 60) — or, while the
user scrubs the replay, the frame asked for (:mod:`webapp.replay`) — and refreshes the
status, the tuning's changes and the plots a few times a second. Every browser tab sees the
same controls and scene, so a change made in one shows in all; each tab has its own plots
panel and camera, placed and framed for its window.
"""

from __future__ import annotations

import errno
import math
import re
import signal
import socket
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import viser

from engine import presets
from engine.files import FileAccess
from engine.params import Params, field_meta, to_json
from engine.runner import SPEED_RANGE, Runner
from engine.snapshot import Snapshot, Status

from .controls import ParamControls
from .edits import Edits
from .entry import Drafts, Field, format_number, parse_number
from .guard import (
    Guard,
    access_lines,
    exposure_warning,
)
from .guard import install as install_guard
from .home import add_home_button
from .plots import Plots
from .replay import Frame, ReplayBuffer, ReplayError, unpack
from .scene import (
    ARM_COLORS,
    BALL_COLORS,
    SHADOWS,
    ImpactGizmos,
    SceneView,
    frame_box,
    pattern_box,
)
from .status import StatusModel, ball_rows, lanes, limit_row
from .studies import StudiesTab
from .tuning import Tuning, TuningView

SNAPSHOT_HZ = 45.0
"""snapshots the engine takes per second (each is drawn once)"""
MAX_FPS = 60.0
"""at most this many scene updates per second"""
POLL_S = 0.003
"""how often to look for a snapshot once one is due [s]"""
IDLE_POLL_S = 0.1
"""how often to look while nobody is connected (plots still sample) [s]"""
STATUS_PERIOD_S = 0.25
PLOT_PERIOD_S = 0.5
MESSAGE_S = 12.0
"""a message (what a button did, a refusal) is shown this long [s]"""
MAIN_WIDTH = 360
"""the control panel, docked right [px]"""
PLOTS_WIDTH = 320
"""the plots panel, docked left on a wide window [px]"""
LEGEND_WIDTH = 250
"""the legend, floating at the top left of the 3D view (where the sky is) [px]"""
NARROW_PX = 1150
"""a window narrower than this gets its plots under the control panel, not beside the view"""
DEFAULT_ASPECT = 1.6
CAMERA_FOV = 0.6
"""vertical field of view of the camera [rad]: narrow, so that the robot in front does not
dwarf the pattern behind it"""
REFRAME_M = 0.1
"""the cameras are pointed again when the pattern's box moves by more than this [m]"""
CAMERA_SETTLE_S = 2.0
"""camera messages this soon after the dashboard pointed the camera are its glide, not the
user's moves [s]"""
LAST_DROP_LEAD_S = 2.0
""""Last drop" shows the replay from this long before the drop [s]"""
STEP_WAIT_S = 3.0
"""how long a Step waits for the engine to finish, to say where it got [s]"""

HIDE_SLIDER_BOXES = (
    "<style>.mantine-Slider-root + .mantine-NumberInput-root { display: none !important; }</style>"
)
"""viser's slider has a number box that acts on every keystroke; each slider here has its
own field that acts when committed, so the box is hidden (CSS of our own page)"""


def _hex(color: tuple[float, ...]) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in color[:3])


def _swatch_line(color: str, dash: str = "") -> str:
    d = f' stroke-dasharray="{dash}"' if dash else ""
    return (
        f'<svg width="22" height="8"><line x1="1" y1="4" x2="21" y2="4" stroke="{color}" '
        f'stroke-width="2.5"{d}/></svg>'
    )


def legend_html() -> str:
    """The 3D view's legend: what each mark is (colours and line styles as drawn)."""
    balls = "".join(f'<span style="color:{_hex(c)}">●</span>' for c in BALL_COLORS)
    left, right = _hex(ARM_COLORS[0]), _hex(ARM_COLORS[1])
    item = '<span style="display:inline-block;margin-right:0.8em">'
    return (
        '<div style="font-size:0.78em;line-height:1.5">'
        f"{item}{balls} balls</span>"
        f"{item}{_swatch_line('#666')} predicted path</span>"
        f"{item}{_swatch_line('#666', '4 3')} planned throw</span>"
        f'{item}<span style="color:{left}">◯</span><span style="color:{right}">◯</span>'
        " intercept + normal</span>"
        f'{item}<span style="color:{left}">✛</span><span style="color:{right}">✛</span>'
        " nominal point b, n; L1…/R1…: lanes</span>"
        f'{item}<span style="color:{left}">■</span> left, '
        f'<span style="color:{right}">■</span> right racket</span>'
        "</div>"
    )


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


@dataclass
class _Tab:
    """What the dashboard keeps per browser tab: its plots panel and how it is placed."""

    client: Any
    panel: Any
    placed: str = "left"
    """'left' (beside the view) or 'below' (under the control panel)"""
    framed_for: tuple[int, int] | None = None
    """the canvas size the camera was last framed for"""
    pose: tuple[float, ...] | None = None
    """the camera pose last seen (a change means the user moved it)"""
    framed_at: float = -math.inf
    """when the camera was last pointed by the dashboard (it glides there for a moment)"""


class Dashboard:
    """The GUI and scene of one viser server for one runner.

    Build it before ``runner.start()`` (it reads the world's shapes once), then
    :meth:`start`; :meth:`stop` ends the update loop and the edit worker (not the runner).
    ``replay``: (name, frames) of a replay file to show, the engine paused.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        runner: Runner,
        *,
        preset: str | None = None,
        preset_dir: Path | None = None,
        guard: Guard | None = None,
        replay: tuple[str, list[Frame]] | None = None,
    ) -> None:
        self.server = server
        self.runner = runner
        self.preset_dir = presets.PRESET_DIR if preset_dir is None else Path(preset_dir)
        self.messages: list[str] = []
        """every message shown to users, oldest first (for tests and logs)"""
        self._message_at = -math.inf
        self.drafts = Drafts(self._report)
        self.edits = Edits(runner, self._report)
        self.guard = guard
        self._stop = threading.Event()
        self._sync = threading.RLock()
        self._thread: threading.Thread | None = None
        self.frames_drawn = 0
        """scene updates sent so far"""
        self.plots = Plots()
        self.status_model = StatusModel()
        self.replay = ReplayBuffer()
        self.replay_t: float | None = None
        """the moment the 3D view shows from the replay (None: live)"""
        self._replay_drawn: float | None = None
        self._timeline_shown: float | None = None
        """the timeline value the server last set: a different value is a client's move whose
        callback has not run yet, which the status loop must not overwrite"""
        self._holding_file: str | None = None
        """the name of a replay file being shown (its frames are not overwritten until the
        engine runs again)"""
        self._tabs: dict[int, _Tab] = {}
        self._box = pattern_box(runner.params)

        names = presets.list_presets(self.preset_dir)
        known = preset if preset in names else None
        self.tuning = Tuning(runner, self.edits, name=known, baseline=runner.params)

        server.gui.configure_theme(
            control_width="medium",
            show_share_button=False,
            dark_mode=False,
            brand_color=(51, 115, 230),
        )
        server.gui.main_panel.dock_right()
        server.gui.main_panel.set_width(MAIN_WIDTH)
        server.scene.set_up_direction("+z")
        server.scene.configure_default_lights(enabled=True, cast_shadow=SHADOWS)
        position, look_at = frame_box(*self._box, aspect=DEFAULT_ASPECT, fov=CAMERA_FOV)
        server.initial_camera.position = tuple(position)
        server.initial_camera.look_at = tuple(look_at)
        server.initial_camera.fov = CAMERA_FOV
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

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
        gui.add_html(HIDE_SLIDER_BOXES)
        self.message = gui.add_markdown("")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Run", viser.Icon.PLAYER_PLAY):
            self._build_run()
        with tabs.add_tab("Tuning", viser.Icon.ADJUSTMENTS) as tuning_tab:
            self.tuning_view = TuningView(
                server, self.tuning, self.edits, before_action=self._acting
            )
        self.controls = ParamControls(
            server,
            self.edits,
            self.drafts,
            parent=tuning_tab,
            extras={"robot": lambda: add_home_button(server, runner, self.edits, self._report)},
            changed=self.tuning.changed,
        )
        self.controls.build(runner.params)
        with tabs.add_tab("Presets", viser.Icon.FILE_DOWNLOAD):
            self._build_presets(known)
        with tabs.add_tab("Studies", viser.Icon.CHART_DOTS):
            self.studies = StudiesTab(
                server,
                runner,
                self.edits,
                self._report,
                preset_dir=self.preset_dir,
                preset_list=self.preset_list,
            )
        self._marks_due = threading.Event()
        self.tuning.listeners.append(self._marks_due.set)
        runner.listeners.append(self.tuning.on_params)
        runner.listeners.append(self._on_params)
        self._robot_notes(first)
        if replay is not None:
            self._open_file(*replay)

    # -- tabs: plots panel and camera ----------------------------------------------------------

    def _connect(self, client: viser.ClientHandle) -> None:
        position, look_at = frame_box(*self._box, aspect=DEFAULT_ASPECT, fov=CAMERA_FOV)
        client.camera.fov = CAMERA_FOV
        client.camera.position = tuple(position)
        client.camera.look_at = tuple(look_at)
        panel = client.gui.add_panel()
        with panel.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots.add_view(client.gui, client.client_id)
        panel.dock_left()
        panel.set_width(PLOTS_WIDTH)
        legend = client.gui.add_panel()
        with legend.add_tab("Legend", viser.Icon.INFO_CIRCLE):
            client.gui.add_markdown(legend_html())
        legend.float(x=12, y=12, width=LEGEND_WIDTH)
        tab = _Tab(client, panel)
        with self._sync:
            self._tabs[client.client_id] = tab

        @client.camera.on_update
        def _(camera: Any) -> None:
            self._camera_moved(tab, camera)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        self.plots.remove_view(client.client_id)
        with self._sync:
            self._tabs.pop(client.client_id, None)

    def _camera_moved(self, tab: _Tab, camera: Any) -> None:
        """A tab's camera message: its canvas size (place its plots, frame the pattern) or
        a move of the view (the user left any field they were typing in)."""
        try:
            w, h = int(camera.image_width), int(camera.image_height)
            pose = tuple(float(x) for x in (*camera.position, *camera.look_at))
        except Exception:
            return
        moved = tab.pose is not None and np.max(np.abs(np.subtract(pose, tab.pose))) > 1e-4
        if moved and time.monotonic() - tab.framed_at > CAMERA_SETTLE_S:
            self.drafts.commit_client(tab.client)  # the user turned the view: they left the field
        tab.pose = pose
        if w <= 0 or h <= 0:
            return
        window = w + MAIN_WIDTH + (PLOTS_WIDTH if tab.placed == "left" else 0)
        if tab.placed == "left" and window < NARROW_PX:
            tab.placed = "below"
            tab.panel.dock_below(self.server.gui.main_panel)
            return  # the canvas changes size: framed at its next message
        if tab.placed == "below" and window >= NARROW_PX + PLOTS_WIDTH:
            tab.placed = "left"
            tab.panel.dock_left()
            tab.panel.set_width(PLOTS_WIDTH)
            return
        size = (w, h)
        old = tab.framed_for
        if old is None or abs(old[0] - w) > 0.03 * w or abs(old[1] - h) > 0.03 * h:
            self.frame(tab.client, size)

    def frame(self, client: Any, size: tuple[int, int] | None = None) -> None:
        """Point ``client``'s camera at the whole pattern (the rackets, every lane, the
        highest throw), for its canvas."""
        tab = self._tabs.get(client.client_id)
        try:
            if size is None:
                size = (int(client.camera.image_width), int(client.camera.image_height))
        except Exception:  # no camera message yet
            size = None
        aspect = size[0] / size[1] if size and size[1] > 0 else DEFAULT_ASPECT
        position, look_at = frame_box(*self._box, aspect=aspect, fov=CAMERA_FOV)
        with client.atomic():
            client.camera.fov = CAMERA_FOV
            client.camera.look_at = tuple(look_at)
            client.camera.position = tuple(position)
        if tab is not None:
            tab.framed_for = size
            tab.framed_at = time.monotonic()

    # -- GUI -----------------------------------------------------------------------------------

    def _acting(self, client: Any) -> None:
        """A tab does something: its typed drafts elsewhere are committed first."""
        if client is not None:
            self.drafts.commit_client(client)

    def _build_run(self) -> None:
        gui, runner, edits = self.server.gui, self.runner, self.edits
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        step = gui.add_button(
            "Step",
            icon=viser.Icon.PLAYER_TRACK_NEXT,
            hint="pause, then advance the ticks below (the time shows milliseconds)",
        )
        self.step_ticks = gui.add_number(
            "ticks per step",
            1,
            min=1,
            max=5000,
            step=1,
            hint="world ticks (world.dt_s each) that one press of Step advances (it pauses first)",
        )
        reset = gui.add_button("Reset", icon=viser.Icon.REFRESH, hint="back to t = 0")
        balls = gui.add_button_group(
            "balls",
            ("Launch a ball", "Drop all"),
            hint="Launch a ball: one more into the pattern, if balls.count allows; Drop all: "
            "every ball out of play (counted as drops), back after the relaunch delay",
        )
        lo, hi = SPEED_RANGE
        self._speed = 1.0
        self.speed = gui.add_slider(
            "speed",
            min=lo,
            max=hi,
            step=0.05,
            initial_value=1.0,
            hint="simulated seconds per wall-clock second — drag, or type below",
        )
        speed_text = gui.add_text(
            "", "1", hint="speed (typed): simulated seconds per wall-clock second, then Enter"
        )
        self.speed_field = self.drafts.add(
            Field(
                speed_text,
                "speed",
                "",
                lambda text: parse_number(text),
                format_number,
                lambda: self._speed,
                lambda value, client: self._set_speed(value, client),
            )
        )
        self.status = gui.add_markdown("")
        with gui.add_folder("Replay (the last 60 s)"):
            self.timeline = gui.add_slider(
                "replay t [s]",
                min=0.0,
                max=1.0,
                step=0.01,
                initial_value=0.0,
                hint="drag to see any moment of the last 60 s again (it pauses the engine); "
                "Resume goes back to live",
            )
            replay_actions = gui.add_button_group(
                "jump",
                ("« Last drop", "Live"),
                hint="Last drop: 2 s before the most recent drop; Live: the engine's present",
            )
            export = gui.add_button(
                "Export replay (.npz)",
                icon=viser.Icon.DOWNLOAD,
                hint="the last 60 s as a file: `juggle replay FILE` opens it",
            )
            self.replay_info = gui.add_markdown("")
        with gui.add_folder("View", expand_by_default=False):
            paths = gui.add_checkbox(
                "parabolas and plans",
                True,
                hint="predicted parabola of each tracked ball up to its next impact, the "
                "planned throw (dashed), the planned intercept (ring) and racket normal",
            )
            trails = gui.add_checkbox("trails", True, hint="a short trail behind each ball")
            gizmos = gui.add_checkbox(
                "impact-point gizmos",
                True,
                hint="drag a nominal impact point b (or turn its direction n) to change it",
            )
            names = gui.add_checkbox(
                "labels", True, hint="'left racket', 'right racket' and the lanes L1…, R1…"
            )
            frame_all = gui.add_button(
                "Frame all",
                icon=viser.Icon.FOCUS_CENTERED,
                hint="point the camera at the whole pattern: both rackets, every lane, the "
                "highest throw (from behind the robot: its left arm on the left)",
            )

        def toggle() -> str:  # decided when applied, after any earlier request
            if runner.status().state == "running":
                runner.pause()
                return f"paused at t = {runner.status().sim_time:.3f} s"
            self._go_live()
            runner.resume()
            return f"running at speed {runner.status().speed:g}×"

        @self.pause_button.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            edits.call(toggle, client=event.client)

        @step.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            ticks = int(self.step_ticks.value)
            edits.call(lambda: self._step(ticks), client=event.client)

        @reset.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            edits.call(self._reset_and_say, client=event.client)

        @balls.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            if balls.value == "Launch a ball":
                edits.call(self._launch, client=event.client)
            else:
                edits.call(self._drop_all, client=event.client)

        @self.speed.on_update
        def _(event: Any) -> None:
            if event.client is not None:
                self._acting(event.client)
                self.drafts.discard(self.speed_field)
                self._set_speed(float(self.speed.value), event.client)

        @self.timeline.on_update
        def _(event: Any) -> None:
            if event.client is not None:
                self._acting(event.client)
                t = float(self.timeline.value)
                self._timeline_shown = t  # taken: the status loop may move the thumb again
                edits.call(lambda: self._scrub(t), client=event.client)

        @replay_actions.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            if replay_actions.value == "Live":
                edits.call(self._live_and_say, client=event.client)
            else:
                edits.call(self._last_drop, client=event.client)

        @export.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            if event.client is None:
                return
            try:
                data = self.replay.to_npz()
            except ReplayError as e:
                self._report(event.client, f"nothing to export: {e}", True)
                return
            span = self.replay.span() or (0.0, 0.0)
            name = f"replay_{span[0]:.0f}-{span[1]:.0f}s.npz"
            event.client.send_file_download(name, data, save_immediately=True)
            self._report(
                event.client,
                f"exported {len(self.replay)} frames ({span[0]:.2f}–{span[1]:.2f} s, "
                f"{len(data) / 1e6:.1f} MB) as {name}: open it with `juggle replay {name}`",
                False,
            )

        @paths.on_update
        def _(event: Any) -> None:
            self._acting(event.client)
            self.scene.show_paths = bool(paths.value)
            self._replay_drawn = None

        @trails.on_update
        def _(event: Any) -> None:
            self._acting(event.client)
            self.scene.show_trails = bool(trails.value)

        @gizmos.on_update
        def _(event: Any) -> None:
            self._acting(event.client)
            self.gizmos.set_visible(bool(gizmos.value))

        @names.on_update
        def _(event: Any) -> None:
            self._acting(event.client)
            self.scene.show_labels = bool(names.value)
            self.gizmos.set_labels(bool(names.value))
            self._replay_drawn = None

        @frame_all.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            if event.client is not None:
                self.frame(event.client)

    def _build_presets(self, preset: str | None) -> None:
        gui, edits = self.server.gui, self.edits
        names = presets.list_presets(self.preset_dir) or ["(none)"]
        start = preset if preset in names else names[0]
        self.preset_list = gui.add_dropdown(
            "preset", names, initial_value=start, hint="JSON files in presets/"
        )
        self.preset_about = gui.add_markdown(self._about(start))
        load = gui.add_button(
            "Load",
            icon=viser.Icon.FOLDER_OPEN,
            hint="load it and reset (asks first if the tuning has unsaved changes)",
        )
        gui.add_markdown("---")
        self.save_name = gui.add_text(
            "save as",
            preset if preset in names else "my_tuning",
            hint="NAME → presets/NAME.json (letters, digits, '_' and '-', at most 64); "
            "the loaded preset's name (saving over it asks first)",
        )
        save = gui.add_button("Save", icon=viser.Icon.DEVICE_FLOPPY)
        download = gui.add_button(
            "Download JSON", icon=viser.Icon.DOWNLOAD, hint="the current tuning as a file"
        )
        upload = gui.add_upload_button(
            "Upload JSON",
            icon=viser.Icon.UPLOAD,
            mime_type="application/json",
            hint="a preset file: validated (every bad key is named), then loaded and reset",
        )

        @self.preset_list.on_update
        def _(event: Any) -> None:
            self._acting(event.client)
            self.preset_about.content = self._about(self.preset_list.value)

        @load.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            name = self.preset_list.value
            edits.call(lambda: self._ask_load(name, event.client), client=event.client)

        @save.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            name = self.save_name.value.strip()
            edits.call(lambda: self._save(name, event.client, overwrite=False), client=event.client)

        @download.on_click
        def _(event: Any) -> None:
            self._acting(event.client)
            if event.client is None:
                return
            name = self.save_name.value.strip()
            if not presets.NAME_PATTERN.match(name):
                name = "tuning"
            data = to_json(self.runner.params).encode("utf-8")
            event.client.send_file_download(f"{name}.json", data, save_immediately=True)

        @upload.on_upload
        def _(event: Any) -> None:
            self._acting(event.client)
            f = upload.value
            edits.call(lambda: self._upload(f.name, f.content), client=event.client)

    def _about(self, name: str) -> str:
        if name not in presets.list_presets(self.preset_dir):
            return ""
        text = presets.description(name, self.preset_dir)
        return f"*{md_escape(text)}*" if text else ""

    # -- actions (run in the edit worker, in order) ---------------------------------------------

    def _step(self, ticks: int) -> str:
        runner = self.runner
        was = runner.status()
        self._go_live()
        runner.pause()
        runner.step_once(ticks)
        deadline = time.monotonic() + STEP_WAIT_S
        target = was.sim_time + ticks * runner.sim.world.dt * 0.5
        st = runner.status()
        while time.monotonic() < deadline and not self._stop.is_set():
            st = runner.status()
            if st.steps_left == 0 and st.sim_time >= target:
                break
            time.sleep(0.01)
        dt_ms = ticks * runner.params.world.dt_s * 1000
        paused = "paused, then " if was.state == "running" else ""
        return (
            f"{paused}stepped {ticks} tick{'s' * (ticks != 1)} ({format_number(dt_ms)} ms) "
            f"to t = {st.sim_time:.3f} s; Resume runs on"
        )

    def _reset_and_say(self) -> str:
        pending = self.runner.status().pending_reset
        self._reset()
        if pending:
            return f"reset to t = 0; the world was rebuilt for {', '.join(pending)}"
        return "reset to t = 0"

    def _launch(self) -> str:
        snap = self.runner.snapshot()
        configured = self.runner.params.balls.count
        in_play = int(np.count_nonzero(snap.ball_active))
        waiting = snap.balls_waiting
        if in_play + waiting >= configured:
            more = f", {waiting} about to enter" if waiting else ""
            return (
                f"nothing to launch: all {configured} configured ball"
                f"{'s' * (configured != 1)} are in play{more} (raise balls.count for another)"
            )
        self.runner.launch_ball()
        return "a ball enters the pattern at its next free slot"

    def _drop_all(self) -> str:
        snap = self.runner.snapshot()
        n = int(np.count_nonzero(snap.ball_active))
        self.runner.drop_all()
        delay = self.runner.params.balls.relaunch_delay_s
        if n == 0:
            return f"no ball was in play; they come back after {delay:g} s"
        return (
            f"dropped {n} ball{'s' * (n != 1)} (counted as drops: the run of hits ends); "
            f"they come back after {delay:g} s"
        )

    def _set_speed(self, value: float, client: Any) -> None:
        """Ask for a speed (from its slider or its field), in order with the edits."""

        def call() -> str:
            try:
                self.runner.set_speed(value)  # ParamError: out of its range
            except Exception:
                self._show_speed(self._speed)
                raise
            self._speed = value
            self._show_speed(value)
            return f"speed {value:g}×"

        self.edits.call(call, client=client)

    def _show_speed(self, value: float) -> None:
        with self._sync:
            if self.speed.value != value:
                self.speed.value = value
            self.drafts.show(self.speed_field, value, resend=True)

    def _adopt(self, params: Params, what: str, name: str | None) -> str:
        """Adopt a whole tree, or refuse it before anything changes (``set_params`` raises
        before it adopts anything: a robot file outside the allowed directories, a tree that
        does not fit the robot, ...)."""
        self.runner.set_params(params)
        self._reset()
        self.tuning.loaded(name, params)
        with self._sync:
            if name is not None:
                self.save_name.value = name
                if name in self.preset_list.options:
                    self.preset_list.value = name
        return f"{what}: loaded and reset"

    def _ask_load(self, name: str, client: Any) -> str | None:
        """Load ``name``; with unsaved changes, ask the tab first."""
        if not self.tuning.dirty or client is None:
            return self._load(name)
        keys = self.tuning.changed_keys()
        listed = ", ".join(self.tuning.name_of(k) for k in keys[:6])
        more = f" and {len(keys) - 6} more" if len(keys) > 6 else ""
        base = f"`{self.tuning.name}`" if self.tuning.name else "the loaded tuning"
        with client.gui.add_modal(f"Load {name} and discard your changes?") as modal:
            client.gui.add_markdown(
                f"{len(keys)} unsaved change{'s' * (len(keys) != 1)} to {base} "
                f"({md_escape(listed)}{more}) will be lost. Save them first under "
                "*Presets → save as* to keep them."
            )
            yes = client.gui.add_button("Discard and load", color="red")
            no = client.gui.add_button("Keep my changes")

        @yes.on_click
        def _(_: Any) -> None:
            modal.close()
            self.edits.call(lambda: self._load(name), client=client)

        @no.on_click
        def _(_: Any) -> None:
            modal.close()
            self._report(client, f"not loaded: your changes to {base} are kept", False)

        return None

    def _load(self, name: str) -> str:
        """A preset of the preset directory, by name only (never a path)."""
        return self._adopt(presets.load_named(name, self.preset_dir), f"preset {name}", name)

    def _upload(self, filename: str, content: bytes) -> str:
        text = content.decode("utf-8")  # UnicodeDecodeError: refused by Edits
        params = presets.parse(text, source=filename or "upload", every_error=True)
        stem = Path(filename or "").stem
        name = stem if presets.NAME_PATTERN.match(stem) else None
        message = self._adopt(params, f"upload {filename}", None)
        if name is not None:
            with self._sync:
                self.save_name.value = name
        return message

    def _save(self, name: str, client: Any, *, overwrite: bool) -> str | None:
        presets.check_name(name)
        path = self.preset_dir / f"{name}.json"
        if path.exists() and not overwrite:
            if client is None:
                raise FileExistsError(f"preset {name!r} exists")
            self._confirm_overwrite(client, name)
            return None
        params = self.runner.params
        presets.save(params, name, overwrite=overwrite, directory=self.preset_dir)
        names = presets.list_presets(self.preset_dir)
        with self._sync:
            self.preset_list.options = names
            self.preset_list.value = name
            self.preset_about.content = self._about(name)
        self.tuning.saved(name, params)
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
        self._go_live()
        self.runner.reset()

    # -- the replay ----------------------------------------------------------------------------

    def _go_live(self) -> None:
        """Leave the replay: the view follows the engine again (a replay file's frames give
        way to the engine's)."""
        self.replay_t = None
        self._replay_drawn = None
        if self._holding_file is not None:
            self._holding_file = None
            self.replay.clear()

    def _live_and_say(self) -> str:
        was = self.replay_t
        self._go_live()
        st = self.runner.status()
        if was is None:
            return f"live already (t = {st.sim_time:.3f} s)"
        return f"live: the engine at t = {st.sim_time:.3f} s ({st.state})"

    def _scrub(self, t: float) -> str | None:
        span = self.replay.span()
        if span is None:
            return "nothing to replay yet"
        if self.runner.status().state == "running":
            self.runner.pause()
        self.replay_t = min(max(t, span[0]), span[1])
        return None

    def _last_drop(self) -> str:
        t_drop = self.replay.last_drop()
        span = self.replay.span()
        if t_drop is None or span is None:
            return f"no drop in the replay ({self._span_text()})"
        if self.runner.status().state == "running":
            self.runner.pause()
        t = max(t_drop - LAST_DROP_LEAD_S, span[0])
        self.replay_t = t
        with self._sync:
            self._show_timeline(span, t)
        return (
            f"replay from t = {t:.2f} s, {t_drop - t:.1f} s before the drop at "
            f"{t_drop:.2f} s: drag the timeline on; Resume goes back to live"
        )

    def _span_text(self) -> str:
        span = self.replay.span()
        return "empty" if span is None else f"{span[0]:.1f}–{span[1]:.1f} s"

    def _show_timeline(self, span: tuple[float, float], t: float, *, follow: bool = False) -> None:
        """Set the timeline's range and thumb; ``follow`` (the status loop) leaves the thumb
        alone while a client's move waits for its callback (viser runs callbacks in a thread
        pool, after it has stored the value)."""
        lo, hi = round(span[0], 2), round(span[1], 2)
        if hi <= lo:
            hi = lo + 0.01
        value = min(max(round(t, 2), lo), hi)
        timeline = self.timeline
        if (timeline.min, timeline.max) != (lo, hi):
            if value < timeline.min or lo > timeline.max:
                timeline.min, timeline.max = lo, hi
            else:
                timeline.max, timeline.min = hi, lo
        if follow and self._timeline_shown is not None and timeline.value != self._timeline_shown:
            return
        if timeline.value != value:
            timeline.value = value
        self._timeline_shown = value

    def _open_file(self, name: str, frames: list[Frame]) -> None:
        """Show a replay file (``juggle replay``): its frames in the buffer, the engine
        paused at the start of its tuning."""
        snap = self.runner.snapshot()
        bodies = len(snap.body_transforms)
        if any(f.poses.shape[0] != bodies for f in frames[:1]):
            self._report(
                None,
                f"replay {name}: its frames have {frames[0].poses.shape[0]} bodies, this "
                f"robot {bodies}: not shown",
                True,
            )
            return
        self.runner.pause()
        self.replay.load(frames, self.runner.params, snap.world_version)
        self._holding_file = name
        t_drop = self.replay.last_drop()
        start = frames[0].t if t_drop is None else max(t_drop - LAST_DROP_LEAD_S, frames[0].t)
        self.replay_t = start
        self._show_timeline((frames[0].t, frames[-1].t), start)
        at = "" if t_drop is None else f", shown from 2 s before its last drop ({t_drop:.2f} s)"
        self._report(
            None,
            f"replay {name}: {len(frames)} frames, t = {frames[0].t:.2f}–{frames[-1].t:.2f} s{at}; "
            "drag the timeline. Resume runs the engine with this tuning from t = 0",
            False,
        )

    # -- reporting and syncing -----------------------------------------------------------------

    def _report(self, client: Any, text: str, error: bool, *, log: bool = True) -> None:
        self.messages.append(text)
        shown = md_escape(text)
        self.message.content = f"**⚠ {shown}**" if error else shown
        self._message_at = time.monotonic()
        if error and log:
            print(f"dashboard: {text}", file=sys.stderr)
        if client is not None and client.client_id in self.server.get_clients():
            client.add_notification(
                title="Refused" if error else "Done",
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
                    return control.key if control.kind != "numbers" else f"{control.key}.{i}"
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
            box = pattern_box(params)
            moved = not all(
                np.allclose(a, b, atol=REFRAME_M) for a, b in zip(box, self._box, strict=True)
            )
            if moved:
                self._box = box
                for tab in list(self._tabs.values()):
                    self.frame(tab.client)

    # -- the update loop -----------------------------------------------------------------------

    def start(self) -> None:
        if not self.runner.alive:
            self.runner.start()
        self.drafts.start()
        self._thread = threading.Thread(target=self._loop, name="webapp-frames", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.drafts.stop()
        self.studies.stop()
        self.edits.stop()

    def _loop(self) -> None:
        """Draw every new snapshot (at most MAX_FPS a second), or the replay's frame; status,
        changes and plots now and then.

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
                st = self.runner.status()
                if snap is not None and snap is not last and now - last_draw >= 1.0 / MAX_FPS:
                    last, last_draw = snap, now
                    self.plots.record(snap)
                    self.status_model.record(snap, st, now)
                    if self._holding_file is None and st.state != "error":
                        self.replay.record(snap, self.runner.params)
                    if snap.world_version != self._world_version:  # a rebuilt world
                        with self._sync, self.server.atomic():
                            self.scene.rebuild(snap.shapes, snap)
                        self._world_version = snap.world_version
                        self._robot_notes(snap)
                    if watched and self.replay_t is None:
                        with self._sync, self.server.atomic():
                            self.scene.draw(snap)
                        self.frames_drawn += 1
                    wait = 0.75 * snapshot_period  # the next one is not due before
                if watched and self.replay_t is not None and self.replay_t != self._replay_drawn:
                    self._draw_replay(self.replay_t)
                if watched and now - last_status >= STATUS_PERIOD_S:
                    last_status = now
                    self._show_status(st, snap)
                    self.tuning_view.refresh_if_needed()
                    if self._marks_due.is_set():
                        self._marks_due.clear()
                        with self._sync:
                            self.controls.refresh_marks()
                    if time.monotonic() - self._message_at > MESSAGE_S and self.message.content:
                        self.message.content = ""
                if watched and now - last_plot >= PLOT_PERIOD_S:
                    last_plot = now
                    self.plots.push()
                if not watched:
                    wait = IDLE_POLL_S
            except Exception:  # keep drawing; say what went wrong
                print(f"dashboard: update loop error:\n{traceback.format_exc()}", file=sys.stderr)
                wait = 0.5
            self._stop.wait(wait)

    def _draw_replay(self, t: float) -> None:
        frame = self.replay.at(t)
        if frame is None:
            return
        snap = self.runner.snapshot()
        shown = unpack(frame, snap.shapes, snap.world_version)
        with self._sync, self.server.atomic():
            self.scene.draw(shown)
        self.frames_drawn += 1
        self._replay_drawn = t

    def _show_status(self, st: Status, snap: Snapshot | None) -> None:
        paused = st.state != "running"
        label = "Resume" if paused else "Pause"
        if self.pause_button.label != label:
            self.pause_button.label = label
            self.pause_button.icon = viser.Icon.PLAYER_PLAY if paused else viser.Icon.PLAYER_PAUSE
        params = self.runner.params
        rates = self.status_model.rates(st.speed)
        state = st.state
        if st.steps_left:
            state += f" (stepping, {st.steps_left} ticks to go)"
        rows = [("state", state), ("sim time", f"{st.sim_time:.3f} s")]
        if st.state == "running":
            if rates.rtf is None:
                rtf = f"measuring… (set {st.speed:g}×)"
            else:
                rtf = f"{rates.rtf:.2f}× (set {st.speed:g}×; last 3 s)"
            rows.append(("real time", rtf))
            if rates.behind and rates.rtf is not None:
                rows.append(
                    (
                        "**⚠ speed**",
                        f"this machine cannot keep {st.speed:g}× (lower the speed, or close "
                        "other programs)",
                    )
                )
        else:
            rows.append(("real time", f"– (paused; set {st.speed:g}×)"))
        if snap is not None:
            rows += ball_rows(snap, params)
            rows += [
                (
                    "hits",
                    f"{snap.hits} (left {snap.hits_per_arm[0]}, right {snap.hits_per_arm[1]})",
                ),
                ("drops", f"{snap.drops}"),
                ("run of hits", f"{snap.consecutive} (best {snap.max_consecutive})"),
            ]
            qp = self.status_model.qp_median()
            qp_text = "–" if qp is None else f"{qp[0]:.0f} / {qp[1]:.0f} µs (median 1 s)"
            failures = f"; {snap.qp_failures} failed" if snap.qp_failures else ""
            rows.append(("QP left / right", qp_text + failures))
            rows.append(limit_row(snap))
            err = snap.last_impact_error_mm
            rows.append(("impact error", "–" if err is None else f"{err:.1f} mm (last hit)"))
            rows.append(("pattern", f"{lanes(params)} lanes, F = {snap.pattern_flight_time:.3f} s"))
        if self.replay_t is not None:
            frame = self.replay.at(self.replay_t)
            span = self._span_text()
            what = f"file {self._holding_file}" if self._holding_file else "the last 60 s"
            if frame is not None:
                c = frame.counters
                rows.insert(
                    0,
                    (
                        "**replay**",
                        f"t = {frame.t:.2f} s of {what} ({span}): {c[0]} hits, {c[3]} drops "
                        "then — Resume or Live to go back",
                    ),
                )
        if st.pending_reset:
            rows.append(("waiting for reset", ", ".join(st.pending_reset)))
        if snap is not None and snap.robot_warnings:
            rows.append(("robot", md_escape("; ".join(snap.robot_warnings))))
        if st.error:
            rows.append(("**engine error**", md_escape(_last_line(st.error))))
        elif snap is not None:
            recent = self.status_model.warning(snap.t)
            if recent is not None:
                rows.append(("last warning", f"{md_escape(recent[0])} ({recent[1]:.1f} s ago)"))
        text = "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)
        if self.status.content != text:
            self.status.content = text
        span = self.replay.span()
        with self._sync:
            if span is not None:
                t = self.replay_t if self.replay_t is not None else span[1]
                self._show_timeline(span, t, follow=True)
            info = (
                f"{len(self.replay)} frames, {self._span_text()}, "
                f"{self.replay.nbytes() / 1e6:.1f} MB"
            )
            if self.replay_info.content != info:
                self.replay_info.content = info


def serve(
    params: Params,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    seed: int = 0,
    preset: str | None = None,
    access: FileAccess | None = None,
    require_token: bool | None = None,
    replay: tuple[str, list[Frame]] | None = None,
) -> int:
    """Run the engine and the dashboard at http://HOST:PORT until Ctrl-C (exit code).

    ``require_token``: None asks for a token unless ``host`` is a loopback address
    (:func:`webapp.guard.token_required`); the URL to open, with the token, is printed.
    ``replay``: (name, frames) of a replay file to show (``juggle replay``)."""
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
    dashboard = Dashboard(server, runner, preset=preset, guard=guard, replay=replay)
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
