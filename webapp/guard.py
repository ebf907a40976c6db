"""What a dashboard client may send, and who may connect: one gate in front of viser.

viser 1.1 trusts its clients. A ``GuiUpdateMessage`` may set *any* attribute of a control's
state (``props``, ``removed``, ``update_cb``), a dropdown takes values outside its options,
ranges are only enforced in the browser, uploads are buffered without bound, a malformed
frame ends in a traceback, and the websocket server checks no ``Origin``. :func:`install`
puts a :class:`Guard` in front of all of it, right after the ``viser.ViserServer`` is built:

* **Who connects** (websockets' ``process_request`` hook, before any GUI state is sent): a
  websocket upgrade must come from the dashboard's own page (``Origin`` equal to the ``Host``
  the browser asked for); without an ``Origin`` (not a browser: scripts, tests) only from this
  machine. On a loopback address the ``Host`` must be a loopback name too (no DNS
  rebinding). With a token (automatic on any non-loopback address) every request needs it:
  ``/?token=...`` once, which sets a cookie for this port and redirects to ``/``; the
  websocket is admitted with that cookie (or ``?token=`` on its URL, for scripts). At most
  :attr:`Limits.clients` connections.
* **What they send** (each connection's ``recv``, before viser decodes a frame): only the
  messages the dashboard's page sends (camera, GUI values, uploads, gizmo drags, a form's
  submit when Enter is pressed in a typed field), each
  checked field by field. A GUI update may change only ``value`` (a button: only a click),
  and the value must fit the control: number type (an int control refuses 2.5), finite,
  within min/max, vector length and ranges, one of a dropdown's options, text of bounded
  length, a checkbox's bool. A refused value is sent back, as the server holds it, to every
  tab, and reported once. Gizmo poses must be finite, inside their bounds, with a unit
  quaternion; camera messages finite. Uploads are bounded in size, parts, time and number
  per client.

Everything dropped gives one log line (``webapp.guard``, rate-limited), never a traceback.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hmac
import http
import http.cookies
import ipaddress
import logging
import math
import secrets
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

import viser
from viser import _messages
from viser.infra import Message

LOG = logging.getLogger("webapp.guard")

Report = Callable[[int, str], None]
"""report(client_id, message): tell the client that sent something refused"""


@dataclasses.dataclass(frozen=True)
class Limits:
    """Bounds on what one dashboard accepts from its clients."""

    text_chars: int = 256
    """longest text a text control accepts [characters]"""
    upload_bytes: int = 1 << 20
    """largest upload (a preset is a few kB) [bytes]"""
    upload_parts: int = 16
    """most parts one upload may announce (the page sends 512 KiB parts)"""
    upload_timeout_s: float = 5.0
    """an upload not complete this long after it started is dropped [s]"""
    uploads_per_client: int = 2
    """uploads one connection may have in flight at once"""
    frame_bytes: int = 2 << 20
    """largest websocket message a client may send (viser allows 50 MB) [bytes]"""
    clients: int = 32
    """most websocket connections at once"""
    messages_per_s: float = 400.0
    """sustained messages per second and connection (a drag sends about 60)"""
    message_burst: int = 800
    """messages a connection may send in a burst above that rate"""
    position_abs_m: float = 100.0
    """any gizmo's position must stay within ±this, unless narrower bounds are set [m]"""
    log_burst: int = 20
    """log lines about dropped messages and refused connections in a burst"""
    log_per_s: float = 1.0
    """... and per second after that (the rest are counted and the count logged)"""


TOKEN_QUERY = "token"
COOKIE_PREFIX = "juggle-token-"
"""the cookie is named per port: cookies are shared by all ports of a host"""
_UNIT_QUATERNION_TOL = 1e-2
_REPORT_EVERY_S = 2.0
"""the same control refused again within this time is not reported again (a drag)"""


# ----------------------------------------------------------------------------------------------
# Addresses and the token decision (pure functions)
# ----------------------------------------------------------------------------------------------


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this machine's loopback."""
    host = host.strip().strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    mapped = getattr(address, "ipv4_mapped", None)  # ::ffff:127.0.0.1 on a dual-stack socket
    return (mapped or address).is_loopback


def token_required(host: str) -> bool:
    """The automatic token policy: needed unless the dashboard listens on loopback only
    (``0.0.0.0``, ``::``, a LAN address or a host name all need one)."""
    return not is_loopback(host)


def _split_host(authority: str) -> tuple[str, int | None] | None:
    """``"127.0.0.1:8080"`` → ``("127.0.0.1", 8080)``; None if it does not parse."""
    try:
        parts = urlsplit(f"//{authority}")
        return (parts.hostname or ""), parts.port
    except ValueError:
        return None


def access_lines(host: str, port: int, token: str | None) -> list[str]:
    """The URLs to print at start (with the token when there is one)."""
    query = f"/?{TOKEN_QUERY}={token}" if token else ""
    shown = f"[{host}]" if ":" in host else host
    if host in ("0.0.0.0", "::", ""):
        import socket

        names = [socket.gethostname(), "127.0.0.1"]
    else:
        names = [shown]
    return [f"http://{name}:{port}{query}" for name in names]


def exposure_warning(host: str, token: str | None) -> str | None:
    """The warning to print when the dashboard is reachable from other machines."""
    if is_loopback(host):
        return None
    guard = "the token in the URL below" if token else "nothing (no token!)"
    return (
        f"WARNING: serving on {host}, reachable from the network; access needs {guard}, "
        "and the connection is plain HTTP (not encrypted): use it on a network you trust, "
        "or bind 127.0.0.1 and use an SSH tunnel"
    )


# ----------------------------------------------------------------------------------------------
# Values: does a value fit a control? (pure functions)
# ----------------------------------------------------------------------------------------------


def _number_problem(
    value: Any, *, integer: bool, lo: float | None = None, hi: float | None = None
) -> str | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"expected a number, got {_short(value)}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"must be a finite number, got {value!r}"
    if integer and isinstance(value, float) and not value.is_integer():
        return f"expected an integer, got {value!r}"
    if lo is not None and value < lo:
        return f"{value!r} is below the minimum {lo:g}"
    if hi is not None and value > hi:
        return f"{value!r} is above the maximum {hi:g}"
    return None


def _numbers_problem(
    value: Any,
    length: int,
    *,
    integer: bool = False,
    lo: Sequence[float] | None = None,
    hi: Sequence[float] | None = None,
) -> str | None:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        return f"expected {length} numbers, got {_short(value)}"
    for i, x in enumerate(value):
        why = _number_problem(
            x,
            integer=integer,
            lo=None if lo is None else lo[i],
            hi=None if hi is None else hi[i],
        )
        if why:
            return f"[{i}]: {why}"
    return None


def _short(value: Any, n: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 1] + "…"


def value_problem(handle: Any, value: Any, limits: Limits | None = None) -> str | None:
    """Why ``value`` does not fit the control ``handle`` (its type and declared range), or
    None if it does. Controls the dashboard does not use take nothing."""
    limits = limits or Limits()
    if getattr(handle, "disabled", False):
        return "the control is disabled"
    if isinstance(handle, viser.GuiUploadButtonHandle):
        return "an upload button takes a file, not a value"
    if isinstance(handle, viser.GuiButtonHandle):
        return None if value is True else "a button can only be clicked"
    if isinstance(handle, viser.GuiCheckboxHandle):
        return None if isinstance(value, bool) else f"expected true or false, got {_short(value)}"
    if isinstance(handle, (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)):
        if isinstance(value, str) and value in tuple(handle.options):
            return None
        return f"{_short(value)} is not one of its options"
    if isinstance(handle, viser.GuiTextHandle):
        if not isinstance(value, str):
            return f"expected text, got {_short(value)}"
        if len(value) > limits.text_chars:
            return f"text of {len(value)} characters (at most {limits.text_chars})"
        return None
    if isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)):
        integer = type(handle.value) is int
        return _number_problem(value, integer=integer, lo=handle.min, hi=handle.max)
    if isinstance(handle, (viser.GuiVector2Handle, viser.GuiVector3Handle)):
        return _numbers_problem(value, len(handle.value), lo=handle.min, hi=handle.max)
    if isinstance(handle, (viser.GuiRgbHandle, viser.GuiRgbaHandle)):
        n = len(handle.value)
        return _numbers_problem(value, n, integer=True, lo=(0,) * n, hi=(255,) * n)
    if isinstance(handle, viser.GuiMultiSliderHandle):
        n = len(handle.value)
        return _numbers_problem(value, n, lo=(handle.min,) * n, hi=(handle.max,) * n)
    return f"a {type(handle).__name__} takes no input"


# ----------------------------------------------------------------------------------------------
# Logging
# ----------------------------------------------------------------------------------------------


class RateLimitedLog:
    """One warning line per event: ``burst`` at once, then ``per_s`` a second; the lines left
    out are counted and the count is given with the next line that gets through."""

    def __init__(self, logger: logging.Logger, *, burst: int, per_s: float) -> None:
        self.logger, self.burst, self.per_s = logger, burst, per_s
        self._tokens = float(burst)
        self._last = time.monotonic()
        self.suppressed = 0

    def __call__(self, text: str) -> None:
        now = time.monotonic()
        self._tokens = min(self.burst, self._tokens + (now - self._last) * self.per_s)
        self._last = now
        if self._tokens < 1.0:
            self.suppressed += 1
            return
        self._tokens -= 1.0
        if self.suppressed:
            text += f" ({self.suppressed} similar lines left out)"
            self.suppressed = 0
        self.logger.warning("%s", text)


class _Bucket:
    """A token bucket: ``rate`` a second, at most ``burst`` at once."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate, self.burst = rate, burst
        self.tokens = float(burst)
        self.last = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


# ----------------------------------------------------------------------------------------------
# The guard
# ----------------------------------------------------------------------------------------------


class _Drop(Exception):
    """A message not passed on to viser. ``restore`` puts the senders' view back;
    ``report`` tells the sender; ``quiet`` drops it without a log line (a benign race: a
    control removed while its update was on the way)."""

    def __init__(
        self,
        reason: str,
        *,
        restore: Callable[[], None] | None = None,
        report: str | None = None,
        quiet: bool = False,
    ) -> None:
        super().__init__(reason)
        self.reason, self.restore, self.report, self.quiet = reason, restore, report, quiet


@dataclasses.dataclass
class _Upload:
    client_id: int
    source: str
    size: int
    part_count: int
    received: set[int] = dataclasses.field(default_factory=set)
    nbytes: int = 0
    timer: asyncio.TimerHandle | None = None
    dead: bool = False
    """dropped (a bad part): kept, and counted against its client, until its time is up"""


class Guard:
    """The gate of one ``viser.ViserServer``; see the module's docstring. Build it with
    :func:`install`."""

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        host: str,
        require_token: bool | None = None,
        limits: Limits | None = None,
    ) -> None:
        self.server = server
        self.host = host
        self.limits = limits or Limits()
        need = token_required(host) if require_token is None else require_token
        self.token: str | None = secrets.token_urlsafe(32) if need else None
        """the access token (None: none needed)"""
        self.port = server.get_port()
        self.cookie_name = f"{COOKIE_PREFIX}{self.port}"
        self.report: Report | None = None
        """told about each refused value (the dashboard shows it to that client)"""
        self.describe: Callable[[Any], str | None] | None = None
        """a control's name in messages (the dashboard: its key), else its label"""
        self.position_bounds: dict[str, tuple[float, float]] = {}
        """gizmo name prefix → (lo, hi) of each coordinate of its position [m]"""
        self.log = RateLimitedLog(LOG, burst=self.limits.log_burst, per_s=self.limits.log_per_s)
        self.dropped = 0
        """messages dropped so far (tests, diagnostics)"""
        self.refused_connections = 0
        self._ws = server._websock_server
        self._inner_process_request: Any = None
        self._admitted: weakref.WeakSet[Any] = weakref.WeakSet()
        self._buckets: dict[int, _Bucket] = {}
        self._viewers: set[int] = set()
        """connections that have sent their camera (viser's "connected" clients)"""
        self._uploads: dict[str, _Upload] = {}
        self._reported: dict[tuple[int, str], float] = {}
        self._checks: dict[type[Message], Callable[[int, Any], None]] = {
            _messages.ViewerCameraMessage: self._check_camera,
            _messages.GuiUpdateMessage: self._check_gui_update,
            _messages.FileTransferStartUpload: self._check_upload_start,
            _messages.FileTransferPart: self._check_upload_part,
            _messages.TransformControlsUpdateMessage: self._check_transform,
            _messages.TransformControlsDragStartMessage: self._check_drag,
            _messages.TransformControlsDragEndMessage: self._check_drag,
            _messages.GuiFormSubmitMessage: self._check_form,
            _messages.GuiFormDirtyMessage: self._check_form,
        }
        """the only messages passed on to viser, each with its check"""

    @property
    def url_query(self) -> str:
        """``?token=...`` to append to the dashboard's URL ("" without a token)."""
        return f"?{TOKEN_QUERY}={self.token}" if self.token else ""

    # -- installing ----------------------------------------------------------------------------

    def _install(self) -> None:
        loop = self._ws._background_event_loop
        if loop is None:
            raise RuntimeError("the viser server is not running")
        asyncio.run_coroutine_threadsafe(self._install_on_loop(), loop).result(timeout=10.0)

    async def _install_on_loop(self) -> None:
        """On viser's event loop (so no connection is half way through the hooks): wrap the
        websockets server's ``process_request``, hook connections, and close any connection
        made before the guard was there."""
        ws_server = _websockets_server()
        self._inner_process_request = ws_server.process_request
        ws_server.process_request = self._process_request
        self._ws.on_client_connect(self._on_connect)
        self._ws.on_client_disconnect(self._on_disconnect)
        for connection in list(self._ws._live_connections.values()):
            await connection.close(1008, "reconnect through the dashboard's guard")

    # -- who connects --------------------------------------------------------------------------

    def _refuse(self, connection: Any, status: http.HTTPStatus, why: str, peer: str) -> Any:
        self.refused_connections += 1
        self.log(f"dashboard guard: refused a request from {peer or '?'}: {why}")
        return connection.respond(status, f"{why}\n")

    def _host_problem(self, host_header: str) -> str | None:
        parsed = _split_host(host_header)
        if parsed is None or not parsed[0]:
            return f"bad Host header {_short(host_header)}"
        if self.token is None and not is_loopback(parsed[0]):
            # a loopback dashboard is only ever asked for by a loopback name: anything else
            # is a name that an attacker's DNS pointed at 127.0.0.1 (DNS rebinding)
            return f"Host {_short(host_header)} is not this machine's loopback"
        return None

    def _same_origin(self, origin: str, host_header: str) -> bool:
        try:
            parts = urlsplit(origin)
            authority = parts.netloc
        except ValueError:
            return False
        return parts.scheme in ("http", "https") and authority.lower() == host_header.lower()

    def _token_ok(self, query: dict[str, str], headers: Any) -> bool:
        if self.token is None:
            return True
        given = query.get(TOKEN_QUERY)
        if given is None:
            jar = http.cookies.SimpleCookie()
            for raw in headers.get_all("Cookie"):
                try:
                    jar.load(raw)
                except http.cookies.CookieError:
                    continue
            morsel = jar.get(self.cookie_name)
            given = None if morsel is None else morsel.value
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def _process_request(self, connection: Any, request: Any) -> Any:
        """websockets' hook, before any handshake or page: refuse, redirect, or pass on."""
        headers = request.headers
        remote = connection.remote_address
        peer = str(remote[0]) if remote else ""
        try:
            parts = urlsplit(request.path)
            pairs = parse_qsl(parts.query, keep_blank_values=True)
            query = dict(pairs)
        except ValueError:
            return self._refuse(connection, http.HTTPStatus.BAD_REQUEST, "bad request path", peer)
        single = {name: headers.get_all(name) for name in ("Host", "Origin", "Upgrade")}
        if any(len(values) > 1 for values in single.values()):
            why = "repeated Host, Origin or Upgrade header"
            return self._refuse(connection, http.HTTPStatus.BAD_REQUEST, why, peer)
        host_header = next(iter(single["Host"]), "")
        why = self._host_problem(host_header)
        if why:
            return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
        upgrade = next(iter(single["Upgrade"]), "").lower() == "websocket"
        if upgrade:
            origin = next(iter(single["Origin"]), None)
            if origin is None:
                if not is_loopback(peer):
                    why = "a websocket without Origin is accepted only from this machine"
                    return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
            elif not self._same_origin(origin, host_header):
                why = f"Origin {_short(origin)} is not this dashboard's ({host_header})"
                return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
            if not self._token_ok(query, headers):
                why = "no valid token: open the URL with ?token= that the server printed"
                return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
            if len(self._ws._live_connections) >= self.limits.clients:
                why = f"{self.limits.clients} connections already"
                return self._refuse(connection, http.HTTPStatus.SERVICE_UNAVAILABLE, why, peer)
            self._admitted.add(connection)
            return self._inner_process_request(connection, request)
        # the page and its files
        if self.token is not None:
            if TOKEN_QUERY in query:
                if not self._token_ok(query, headers):
                    why = "wrong token: open the URL that the server printed"
                    return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
                rest = urlencode([(k, v) for k, v in pairs if k != TOKEN_QUERY])
                response = connection.respond(http.HTTPStatus.FOUND, "")
                # always to the page itself: a path from the request could lead elsewhere
                response.headers["Location"] = "/" + (f"?{rest}" if rest else "")
                response.headers["Set-Cookie"] = (
                    f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                )
                response.headers["Cache-Control"] = "no-store"
                return response
            if not self._token_ok(query, headers):
                why = "this dashboard needs its token: open the URL with ?token= it printed"
                return self._refuse(connection, http.HTTPStatus.FORBIDDEN, why, peer)
        return self._inner_process_request(connection, request)

    async def _on_connect(self, conn: Any) -> None:
        connection = self._ws._live_connections.get(conn.client_id)
        if connection is None:
            return
        if connection not in self._admitted:  # its handshake began before the guard
            await connection.close(1008, "reconnect through the dashboard's guard")
            return
        connection.protocol.max_message_size = self.limits.frame_bytes
        self._buckets[conn.client_id] = _Bucket(
            self.limits.messages_per_s, self.limits.message_burst
        )
        recv = connection.recv
        client_id = conn.client_id

        async def guarded_recv(decode: bool | None = None) -> Any:
            while True:
                raw = await recv()
                if self.admit(client_id, raw):
                    return raw

        connection.recv = guarded_recv

    def _on_disconnect(self, conn: Any) -> None:
        self._buckets.pop(conn.client_id, None)
        self._viewers.discard(conn.client_id)
        for uuid, upload in list(self._uploads.items()):
            if upload.client_id == conn.client_id:
                self._end_upload(uuid)
        for key in [k for k in self._reported if k[0] == conn.client_id]:
            self._reported.pop(key, None)

    # -- what they send ------------------------------------------------------------------------

    def admit(self, client_id: int, raw: Any) -> bool:
        """Whether the frame ``raw`` from ``client_id`` goes on to viser (on viser's loop)."""
        try:
            bucket = self._buckets.get(client_id)
            if bucket is not None and not bucket.take():
                raise _Drop(f"more than {self.limits.messages_per_s:g} messages a second")
            if not isinstance(raw, bytes):
                raise _Drop("a text frame (viser speaks binary msgpack)")
            try:
                message = Message.deserialize(raw)
            except Exception as e:
                raise _Drop(f"an undecodable frame ({type(e).__name__})") from None
            check = self._checks.get(type(message))
            if check is None:
                raise _Drop(f"{type(message).__name__} is not accepted")
            camera = type(message) is _messages.ViewerCameraMessage
            if not camera and client_id not in self._viewers:
                # viser would change the control's state but run none of its callbacks
                raise _Drop(f"{type(message).__name__} before the viewer's camera")
            check(client_id, message)
            if camera:
                self._viewers.add(client_id)
            return True
        except _Drop as d:
            self._dropped(client_id, d)
            return False
        except Exception as e:  # a bug here must not open the gate or kill the connection
            self._dropped(client_id, _Drop(f"guard error {type(e).__name__}: {e}"))
            return False

    def _dropped(self, client_id: int, d: _Drop) -> None:
        self.dropped += 1
        if d.restore is not None:
            try:
                d.restore()
            except Exception as e:
                LOG.warning("dashboard guard: could not restore a view: %s", e)
        if not d.quiet:
            self.log(f"dashboard guard: dropped a message from client {client_id}: {d.reason}")
        if d.report is not None and self.report is not None:
            key = (client_id, d.report.split(":", 1)[0])
            now = time.monotonic()
            if now - self._reported.get(key, -math.inf) >= _REPORT_EVERY_S:
                self._reported[key] = now
                try:
                    self.report(client_id, d.report)
                except Exception as e:
                    LOG.warning("dashboard guard: could not report: %s", e)

    def _client(self, client_id: int) -> Any:
        return self.server._connected_clients.get(client_id)

    def _gui_handle(self, client_id: int, uuid: Any) -> Any:
        if not isinstance(uuid, str):
            return None
        handle = self.server.gui._gui_input_handle_from_uuid.get(uuid)
        if handle is None:
            client = self._client(client_id)
            if client is not None:
                handle = client.gui._gui_input_handle_from_uuid.get(uuid)
        if handle is None or handle._impl.removed:
            return None
        return handle

    def _check_form(self, client_id: int, m: Any) -> None:
        """A form's submit (Enter in one of its fields) or first edit: only for a form."""
        uuid = m.uuid
        handle = None
        if isinstance(uuid, str):
            handle = self.server.gui._container_handle_from_uuid.get(uuid)
            client = self._client(client_id)
            if handle is None and client is not None:
                handle = client.gui._container_handle_from_uuid.get(uuid)
        if not isinstance(handle, viser.GuiFormHandle) or handle._impl.removed:
            raise _Drop(f"{type(m).__name__} is not accepted for no form ({_short(uuid)})")

    def _check_camera(self, client_id: int, m: Any) -> None:
        why = (
            _numbers_problem(m.wxyz, 4)
            or _numbers_problem(m.position, 3)
            or _numbers_problem(m.look_at, 3)
            or _numbers_problem(m.up_direction, 3)
            or _numbers_problem((m.fov, m.near, m.far), 3)
            or _numbers_problem(
                (m.image_height, m.image_width), 2, integer=True, lo=(0, 0), hi=(1 << 16,) * 2
            )
        )
        if why:
            raise _Drop(f"ViewerCameraMessage: {why}")

    def _check_gui_update(self, client_id: int, m: Any) -> None:
        if not isinstance(m.updates, dict):
            raise _Drop("GuiUpdateMessage without a dict of updates")
        handle = self._gui_handle(client_id, m.uuid)
        if handle is None:
            raise _Drop(f"GuiUpdateMessage for no control ({_short(m.uuid)})", quiet=True)
        if list(m.updates) != ["value"]:
            asked = ", ".join(str(k)[:20] for k in m.updates) or "nothing"
            raise _Drop(f"GuiUpdateMessage may change only a value, not {asked}")
        value = m.updates["value"]
        why = value_problem(handle, value, self.limits)
        if why is None:
            return
        label = (self.describe(handle) if self.describe else None) or (
            getattr(handle, "label", "") or type(handle).__name__
        )
        restore = None
        if not isinstance(handle, (viser.GuiButtonHandle, viser.GuiUploadButtonHandle)):
            restore = self._restorer(handle)
        raise _Drop(
            f"{label!r} = {_short(value)}: {why}", restore=restore, report=f"{label}: {why}"
        )

    @staticmethod
    def _restorer(handle: Any) -> Callable[[], None]:
        """Send the server's value of ``handle`` to every client that sees it."""

        def restore() -> None:
            impl = handle._impl
            impl.gui_api._websock_interface.queue_message(
                _messages.GuiUpdateMessage(impl.uuid, {"value": impl.value})
            )

        return restore

    def _transform_handle(self, client_id: int, owner: Any, name: Any) -> Any:
        if not isinstance(name, str) or not isinstance(owner, str):
            raise _Drop("a gizmo message without a name and owner")
        if owner == "":
            scene = self.server.scene
        else:
            client = self._client(client_id)
            if client is None or owner != str(client_id):
                raise _Drop(f"a gizmo message for another owner ({_short(owner)})")
            scene = client.scene
        handle = scene._handle_from_transform_controls_name.get(name)
        if handle is None:
            raise _Drop(f"a message for no gizmo ({_short(name)})", quiet=True)
        return handle

    def _check_drag(self, client_id: int, m: Any) -> None:
        self._transform_handle(client_id, m.owner, m.name)

    def _bounds(self, name: str) -> tuple[float, float]:
        for prefix, bounds in self.position_bounds.items():
            if name.startswith(prefix):
                return bounds
        return -self.limits.position_abs_m, self.limits.position_abs_m

    def _check_transform(self, client_id: int, m: Any) -> None:
        handle = self._transform_handle(client_id, m.owner, m.name)
        why = _numbers_problem(m.wxyz, 4) or _numbers_problem(m.position, 3)
        if why:
            raise _Drop(f"gizmo {m.name}: {why}")
        norm = math.sqrt(sum(float(x) ** 2 for x in m.wxyz))
        lo, hi = self._bounds(m.name)
        if abs(norm - 1.0) > _UNIT_QUATERNION_TOL:
            why = f"its orientation is not a unit quaternion (norm {norm:.3g})"
        else:
            why = _numbers_problem(m.position, 3, lo=(lo,) * 3, hi=(hi,) * 3)
            why = why and f"its position {why}"
        if why:

            def restore() -> None:  # every client's gizmo back where the server has it
                impl = handle._impl
                impl.api._queue_scene_message(
                    _messages.SetPositionMessage(impl.name, tuple(map(float, impl.position)))
                )
                impl.api._queue_scene_message(
                    _messages.SetOrientationMessage(impl.name, tuple(map(float, impl.wxyz)))
                )

            raise _Drop(f"gizmo {m.name}: {why}", restore=restore, report=f"gizmo: {why}")

    def _check_upload_start(self, client_id: int, m: Any) -> None:
        limits = self.limits
        handle = self._gui_handle(client_id, m.source_component_uuid)
        if not isinstance(handle, viser.GuiUploadButtonHandle):
            raise _Drop("an upload for no upload button")
        why = _number_problem(m.size_bytes, integer=True, lo=0) or _number_problem(
            m.part_count, integer=True, lo=0
        )
        if why or not all(isinstance(s, str) for s in (m.transfer_uuid, m.filename, m.mime_type)):
            raise _Drop(f"a malformed upload start ({why or 'names'})")
        if max(len(m.transfer_uuid), len(m.filename), len(m.mime_type)) > limits.text_chars:
            raise _Drop("an upload with overlong names")
        if m.transfer_uuid in self._uploads:
            raise _Drop("an upload that is already under way")
        too = None
        if m.size_bytes > limits.upload_bytes:
            too = f"{m.size_bytes} bytes (at most {limits.upload_bytes})"
        elif m.part_count > limits.upload_parts or (m.part_count == 0) != (m.size_bytes == 0):
            too = f"{m.part_count} parts for {m.size_bytes} bytes (at most {limits.upload_parts})"
        elif sum(u.client_id == client_id for u in self._uploads.values()) >= (
            limits.uploads_per_client
        ):
            too = f"more than {limits.uploads_per_client} uploads at once"
        if too:
            raise _Drop(
                f"upload {_short(m.filename)}: {too}",
                report=f"upload refused: {too}",
            )
        if m.part_count == 0:
            return  # an empty file: viser completes it at once
        upload = _Upload(client_id, m.source_component_uuid, m.size_bytes, m.part_count)
        upload.timer = asyncio.get_running_loop().call_later(
            limits.upload_timeout_s, self._expire, m.transfer_uuid
        )
        self._uploads[m.transfer_uuid] = upload

    def _check_upload_part(self, client_id: int, m: Any) -> None:
        upload = self._uploads.get(m.transfer_uuid) if isinstance(m.transfer_uuid, str) else None
        if upload is None or upload.client_id != client_id:
            raise _Drop("a part of no upload under way")
        if upload.source != m.source_component_uuid or upload.dead:
            raise _Drop("a part of an upload dropped or for another control")
        index = m.part_index
        if isinstance(index, bool) or not isinstance(index, int):
            raise _Drop("an upload part without an index")
        if not 0 <= index < upload.part_count or index in upload.received:
            raise _Drop(f"upload part {index} of {upload.part_count} (repeated or out of range)")
        if not isinstance(m.content, bytes) or upload.nbytes + len(m.content) > upload.size:
            self._kill_upload(m.transfer_uuid)
            raise _Drop("upload parts larger than announced: upload dropped")
        upload.received.add(index)
        upload.nbytes += len(m.content)
        if len(upload.received) == upload.part_count:  # complete: viser takes it from here
            self._forget_upload(m.transfer_uuid)

    def _forget_upload(self, uuid: str) -> _Upload | None:
        upload = self._uploads.pop(uuid, None)
        if upload is not None and upload.timer is not None:
            upload.timer.cancel()
        return upload

    def _drop_buffers(self, uuid: str, client_id: int) -> None:
        """Drop what viser buffered of an upload (server- and client-scoped controls)."""
        self.server.gui._current_file_upload_states.pop(uuid, None)
        client = self._client(client_id)
        if client is not None:
            client.gui._current_file_upload_states.pop(uuid, None)

    def _end_upload(self, uuid: str) -> None:
        """Forget an upload and drop what viser buffered of it."""
        upload = self._forget_upload(uuid)
        if upload is not None:
            self._drop_buffers(uuid, upload.client_id)

    def _kill_upload(self, uuid: str) -> None:
        """Drop an upload's buffers now, and again once viser has seen everything sent before
        (its start may still be on its way to viser); the record stays until its time is up,
        so that a client cannot start another one in its place at once."""
        upload = self._uploads.get(uuid)
        if upload is None:
            return
        upload.dead = True
        self._drop_buffers(uuid, upload.client_id)
        asyncio.get_running_loop().call_soon(self._drop_buffers, uuid, upload.client_id)

    def _expire(self, uuid: str) -> None:
        upload = self._uploads.get(uuid)
        if upload is None:
            return
        self._end_upload(uuid)
        if upload.dead:
            return
        self.dropped += 1
        self.log(
            f"dashboard guard: dropped an upload from client {upload.client_id}: "
            f"{len(upload.received)} of {upload.part_count} parts after "
            f"{self.limits.upload_timeout_s:g} s"
        )

    @property
    def uploads_in_flight(self) -> int:
        """uploads under way (or dropped and not yet timed out)"""
        return len(self._uploads)


def _websockets_server() -> Any:
    """The ``websockets`` server that viser's ``start_server`` coroutine is serving with
    (viser keeps it in a local variable only). Call on viser's event loop."""
    import websockets.asyncio.server

    for task in asyncio.all_tasks():
        coro = task.get_coro()
        frame = getattr(coro, "cr_frame", None)
        if frame is None or not getattr(coro, "__qualname__", "").endswith("start_server"):
            continue
        server = frame.f_locals.get("serve_future")  # ``async with serve(...) as`` a Server
        if isinstance(server, websockets.asyncio.server.Server):
            return server
    raise RuntimeError(
        f"cannot find viser {viser.__version__}'s websocket server to guard it "
        "(webapp.guard knows viser 1.1's internals)"
    )


def install(
    server: viser.ViserServer,
    *,
    host: str | None = None,
    require_token: bool | None = None,
    limits: Limits | None = None,
) -> Guard:
    """Put a :class:`Guard` in front of ``server`` (call right after building it).

    ``require_token``: None decides by ``host`` (:func:`token_required`: a token unless the
    server listens on loopback only); True or False force it."""
    guard = Guard(
        server,
        host=server.get_host() if host is None else host,
        require_token=require_token,
        limits=limits,
    )
    guard._install()
    return guard
