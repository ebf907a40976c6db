"""Shared pieces of the web tests: a free port, a dashboard on it, and a websocket client
that speaks viser's wire protocol like a browser tab does (imported explicitly by the tests).

The client keeps what the server sent it: GUI elements by uuid (with their props and values,
updates applied), scene nodes by name, notifications and file downloads. It can set a GUI
value, click a button and upload a file exactly as the viser front end would, and send
hand-made messages and raw frames with headers of its choice, as a hostile client would.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
import uuid as uuidlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np
import viser
import websockets.sync.client
import zstandard
from viser import _messages

from engine import presets
from engine.runner import Runner
from webapp import guard as guardlib
from webapp.app import SNAPSHOT_HZ, Dashboard


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0, period: float = 0.02) -> Any:
    """Poll until ``predicate()`` is truthy; return it (or fail after ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {predicate}")
        time.sleep(period)


# ----------------------------------------------------------------------------------------------
# The wire format (see viser/infra/_infra.py: _message_producer)
# ----------------------------------------------------------------------------------------------


def _resolve(obj: Any, buffers: list[np.ndarray]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            return buffers[obj["__binary_index"]].view(np.dtype(obj["dtype"]))
        return {k: _resolve(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve(v, buffers) for v in obj]
    return obj


def decode_frame(raw: bytes) -> list[dict]:
    """One websocket frame from the server → its messages as dicts (arrays resolved)."""
    inner_size = int.from_bytes(raw[0:8], "little")
    compressed_size = int.from_bytes(raw[8:16], "little")
    compressed = raw[16 : 16 + compressed_size]
    inner = zstandard.ZstdDecompressor().decompress(compressed, max_output_size=inner_size)
    payload = msgspec.msgpack.decode(inner)
    offset = 16 + compressed_size
    buffers = []
    for length in payload.get("binaryBufferLengths", ()):
        offset += (8 - offset % 8) % 8
        buffers.append(np.frombuffer(raw, dtype=np.uint8, count=length, offset=offset))
        offset += length
    return [_resolve(m, buffers) for m in payload["messages"]]


def encode(message: _messages.Message) -> bytes:
    """A client → server message, as the front end sends it."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


@dataclass
class Gui:
    uuid: str
    type: str
    props: dict
    value: Any
    container: str


@dataclass
class Client:
    """A websocket client of a viser server (one 'browser tab')."""

    url: str
    headers: dict[str, str] | None = None
    """extra request headers of the websocket upgrade (Origin, Cookie, ...)"""
    camera: bool = True
    """send the viewer's camera at once, as a page does (it makes the tab a client)"""
    gui: dict[str, Gui] = field(default_factory=dict)
    scene: dict[str, dict] = field(default_factory=dict)
    notifications: list[dict] = field(default_factory=list)
    downloads: dict[str, dict] = field(default_factory=dict)
    modals: dict[str, str] = field(default_factory=dict)
    frames: int = 0
    replayed: bool = False
    """the server has sent everything it had before we connected"""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.ws = websockets.sync.client.connect(
            self.url,
            subprotocols=[f"viser-v{viser.__version__}"],
            additional_headers=self.headers,
            max_size=None,
            open_timeout=10,
        )
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()
        if self.camera:  # a client counts as connected once it has sent its camera
            self.send_camera()

    def send_camera(self) -> None:
        self.send(
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(2.0, 0.0, 1.0),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=720,
                image_width=1280,
                look_at=(0.5, 0.0, 0.5),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()
        self._thread.join(timeout=5)

    def send(self, message: _messages.Message) -> None:
        self.ws.send(encode(message))

    def send_dict(self, message: dict) -> None:
        """A hand-made message: any fields, any values (``type`` names the message)."""
        self.ws.send(msgspec.msgpack.encode(message))

    def send_raw(self, frame: bytes | str) -> None:
        """One websocket frame as it is (a str is sent as a text frame)."""
        self.ws.send(frame)

    @property
    def open(self) -> bool:
        return self._thread.is_alive()

    # -- receiving -----------------------------------------------------------------------------

    def _receive(self) -> None:
        try:
            for raw in self.ws:
                assert isinstance(raw, bytes)
                for m in decode_frame(raw):
                    with self._lock:
                        self._apply(m)
                self.frames += 1
        except Exception:  # closed
            return

    def _apply(self, m: dict) -> None:
        kind = m.get("type", "")
        if kind.startswith("Gui") and "props" in m and "uuid" in m and "container_uuid" in m:
            self.gui[m["uuid"]] = Gui(
                m["uuid"], kind, dict(m["props"]), m.get("value"), m["container_uuid"]
            )
        elif kind == "GuiUpdateMessage":
            g = self.gui.get(m["uuid"])
            if g is not None:
                for k, v in m["updates"].items():
                    if k == "value":
                        g.value = v
                    else:
                        g.props[k] = v
        elif kind == "GuiRemoveMessage":
            self.gui.pop(m["uuid"], None)
        elif kind == "ReplayDoneMessage":
            self.replayed = True
        elif kind == "GuiModalMessage":
            self.modals[m["uuid"]] = m["title"]
        elif kind == "GuiCloseModalMessage":  # the page drops what the modal held
            self.modals.pop(m["uuid"], None)
            for uuid in [u for u, g in self.gui.items() if g.container == m["uuid"]]:
                self.gui.pop(uuid, None)
        elif kind == "NotificationShowMessage":
            self.notifications.append(dict(m["props"]))
        elif kind == "FileTransferStartDownload":
            self.downloads[m["transfer_uuid"]] = {"filename": m["filename"], "parts": {}}
        elif kind == "FileTransferPart":
            d = self.downloads.get(m["transfer_uuid"])
            if d is not None:
                d["parts"][m["part_index"]] = bytes(m["content"])
        elif kind == "SetPositionMessage":
            self.scene.setdefault(m["name"], {})["position"] = m["position"]
        elif kind == "SetOrientationMessage":
            self.scene.setdefault(m["name"], {})["wxyz"] = m["wxyz"]
        elif kind == "SceneNodeUpdateMessage":
            self.scene.setdefault(m["name"], {}).update(m["updates"])
        elif kind == "RemoveSceneNodeMessage":
            self.scene.pop(m["name"], None)
        elif "name" in m and "props" in m:
            self.scene[m["name"]] = dict(m["props"])

    # -- queries -------------------------------------------------------------------------------

    def find(self, *, label: str | None = None, hint_starts: str | None = None) -> list[Gui]:
        with self._lock:
            out = []
            for g in self.gui.values():
                if label is not None and g.props.get("label") != label:
                    continue
                hint = g.props.get("hint") or ""
                if hint_starts is not None and not hint.startswith(hint_starts):
                    continue
                out.append(g)
            return out

    def one(
        self, *, label: str | None = None, hint_starts: str | None = None, timeout: float = 10.0
    ) -> Gui:
        found = wait_for(lambda: self.find(label=label, hint_starts=hint_starts), timeout)
        assert len(found) == 1, f"{len(found)} elements match {label=} {hint_starts=}"
        return found[0]

    def value_of(self, uuid: str) -> Any:
        with self._lock:
            return self.gui[uuid].value

    # -- acting like a user --------------------------------------------------------------------

    def set_value(self, uuid: str, value: Any) -> None:
        """Like a user's edit: the control shows the value at once, and it is sent."""
        with self._lock:
            g = self.gui.get(uuid)
            if g is not None:
                g.value = value
        self.send(_messages.GuiUpdateMessage(uuid, {"value": value}))

    def click(self, uuid: str) -> None:
        self.send(_messages.GuiUpdateMessage(uuid, {"value": True}))

    def press(self, uuid: str, option: str) -> None:
        """Click one button of a button group."""
        self.send(_messages.GuiUpdateMessage(uuid, {"value": option}))

    def form_of(self, uuid: str) -> str:
        """The form a control sits in (through its folders)."""
        with self._lock:
            g = self.gui[uuid]
            while g.type != "GuiFormMessage":
                g = self.gui[g.container]
            return g.uuid

    def submit(self, uuid: str) -> None:
        """Press Enter in control ``uuid``: the browser submits its form."""
        self.send(_messages.GuiFormSubmitMessage(self.form_of(uuid)))

    def type(self, uuid: str, text: Any) -> None:
        """Type ``text`` into a field and press Enter."""
        self.set_value(uuid, text)
        self.submit(uuid)

    def upload(self, uuid: str, filename: str, content: bytes) -> None:
        transfer = str(uuidlib.uuid4())
        chunk = 64 * 1024
        parts = [content[i : i + chunk] for i in range(0, len(content), chunk)]
        self.send(
            _messages.FileTransferStartUpload(
                source_component_uuid=uuid,
                transfer_uuid=transfer,
                filename=filename,
                mime_type="application/json",
                part_count=len(parts),
                size_bytes=len(content),
            )
        )
        for i, part in enumerate(parts):
            self.send(_messages.FileTransferPart(uuid, transfer, i, part))


# ----------------------------------------------------------------------------------------------
# A running dashboard
# ----------------------------------------------------------------------------------------------


@dataclass
class Served:
    server: viser.ViserServer
    runner: Runner
    dashboard: Dashboard
    guard: guardlib.Guard
    port: int

    @property
    def url(self) -> str:
        """The page, with the token when one is needed (as ``juggle serve`` prints it)."""
        return f"http://127.0.0.1:{self.port}/{self.guard.url_query}"

    def client(self, *, headers: dict[str, str] | None = None, query: str | None = None) -> Client:
        """A connected tab; ``query`` defaults to the token, if any."""
        q = self.guard.url_query if query is None else query
        c = Client(f"ws://127.0.0.1:{self.port}/{q}", headers=headers)
        wait_for(lambda: c.replayed)
        return c


@contextlib.contextmanager
def serving(
    preset: str = "one_ball",
    *,
    preset_dir=None,
    require_token: bool = False,
    limits: guardlib.Limits | None = None,
) -> Iterator[Served]:
    """An engine and its dashboard on a free port, running in real time, behind the guard."""
    params = presets.load(preset, preset_dir) if preset_dir else presets.load(preset)
    port = free_port()
    runner = Runner(params, seed=0, snapshot_hz=SNAPSHOT_HZ)
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    guard = guardlib.install(server, require_token=require_token, limits=limits)
    dashboard = Dashboard(server, runner, preset=preset, preset_dir=preset_dir, guard=guard)
    dashboard.start()
    try:
        yield Served(server, runner, dashboard, guard, server.get_port())
    finally:
        dashboard.stop()
        runner.stop()
        server.stop()
