"""Typed entries that act only when committed: number, vector and text fields.

viser's number inputs send every keystroke (typing "45" sets 4, then 45; a refused "5000"
leaves 5 behind; "1e5" cannot even be typed: its number box drops the "e"), and its client
sends nothing when a field loses focus. So a scalar is typed into a *text* field, parsed on
the server (scientific notation welcome), and what a tab types into any field — text, or
viser's vector and number boxes — is only a **draft** until it is committed:

* on **Enter** (the fields sit in a viser form; Enter submits it: ``GuiFormSubmitMessage``),
* when the same tab **does anything else** (another field, a slider, a button, a gizmo, the
  camera): it has left the field,
* or :data:`IDLE_COMMIT_S` after its last keystroke (a draft never lingers unseen).

A draft is marked ✎ in its label. An entry that does not parse, or that the engine refuses,
puts the engine's value back in every tab and says why — a field is never left blank or
wrong. viser's client sends at most
one message per 50 ms and keeps only the latest, so a keystroke less than 50 ms before Enter
can be lost in the browser; the field then shows what was applied.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

IDLE_COMMIT_S = 5.0
"""a draft is committed this long after its last keystroke [s]"""
DRAFT_MARK = " ✎"
"""appended to the label of a field holding a draft"""
_SPLIT = re.compile(r"[\s,;]+")


class EntryError(ValueError):
    """Typed text that is not a value of its field (the message says what is expected)."""


# ----------------------------------------------------------------------------------------------
# Text ↔ values (pure functions)
# ----------------------------------------------------------------------------------------------


def format_number(x: float | int) -> str:
    """A number as a person would type it: integers plain, others with up to 6 significant
    digits, decades as ``1e5`` / ``1e-6`` (not ``1e+05``)."""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int):
        return str(x)
    if not math.isfinite(x):
        return str(x)
    text = f"{x:.6g}"
    if "e" in text:
        mantissa, exp = text.split("e")
        text = f"{mantissa}e{int(exp)}"
    return text


def parse_number(text: Any, *, integer: bool = False, what: str = "a number") -> float | int:
    """Typed text → a finite number (``"45"``, ``"-0.5"``, ``"1e5"``, ``"2.5E-3"``, ``"1_000"``).
    ``integer``: a whole number (``"3"``, ``"3.0"``, ``"1e3"``; not ``"2.5"``)."""
    if not isinstance(text, str):
        raise EntryError(f"expected text, got {type(text).__name__}")
    s = text.strip()
    if not s:
        raise EntryError(f"the field is empty: type {what}")
    try:
        x = float(s)
    except ValueError:
        shown = s if len(s) <= 24 else s[:23] + "…"
        raise EntryError(f"{shown!r} is not {what} (digits, '.', '-', and e.g. 1e5)") from None
    if not math.isfinite(x):
        raise EntryError(f"{s!r} is not a finite number")
    if integer:
        if not x.is_integer():
            raise EntryError(f"{s!r} is not a whole number")
        return int(x)
    return x


def format_numbers(values: Any) -> str:
    return ", ".join(format_number(x) for x in values)


def parse_numbers(
    text: Any, length: int | None = None, *, integer: bool = False
) -> tuple[float | int, ...]:
    """``"0.55, 0.25, 0.45"`` (commas and/or spaces, brackets optional) → numbers."""
    if not isinstance(text, str):
        raise EntryError(f"expected text, got {type(text).__name__}")
    s = text.strip().strip("[]()").strip()
    parts = [p for p in _SPLIT.split(s) if p]
    if length is not None and len(parts) != length:
        names = "x, y, z" if length == 3 else f"{length} numbers"
        raise EntryError(f"expected {length} numbers ({names}), got {len(parts)}")
    return tuple(parse_number(p, integer=integer) for p in parts)


def resend_value(handle: Any) -> None:
    """Send a control's server-side value to every tab again (viser skips a value that did
    not change on the server, but a tab may show another one)."""
    from viser import _messages

    impl = handle._impl
    impl.gui_api._websock_interface.queue_message(
        _messages.GuiUpdateMessage(impl.uuid, {"value": impl.value})
    )


# ----------------------------------------------------------------------------------------------
# Fields and their drafts
# ----------------------------------------------------------------------------------------------


@dataclass
class Field:
    """A text field whose value acts only when committed."""

    handle: Any
    """the viser text handle"""
    name: str
    """how messages call it (a tree key, or a label)"""
    label: str
    """its label without marks"""
    parse: Callable[[Any], Any]
    """what the handle holds (typed text, or viser's numbers) → value (raises
    :class:`EntryError`)"""
    format: Callable[[Any], Any]
    """value → what the handle shows"""
    current: Callable[[], Any]
    """the engine's value now (what a refused entry goes back to)"""
    commit: Callable[[Any, Any], None]
    """commit(value, client): ask for it (the asker reports refusals and calls
    :meth:`Drafts.restore`)"""
    marks: Callable[[], str] = lambda: ""
    """more marks for the label (a tuning view's "changed" mark)"""


@dataclass
class _Draft:
    client: Any
    """the tab that typed it (its messages are reported there)"""
    text: Any
    at: float
    """when it was last typed (monotonic) [s]"""


@dataclass
class Drafts:
    """The drafts of every field, per tab, and when they are committed (see the module)."""

    report: Callable[[Any, str, bool], None]
    """report(client or None, message, is_error)"""
    idle_s: float = IDLE_COMMIT_S
    fields: dict[str, Field] = field(default_factory=dict)
    """by the handle's uuid"""
    _pending: dict[str, _Draft] = field(default_factory=dict)
    _lock: threading.RLock = field(default_factory=threading.RLock)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    # -- fields --------------------------------------------------------------------------------

    def add(self, f: Field) -> Field:
        """Register a field: its keystrokes become drafts."""
        uuid = f.handle._impl.uuid
        with self._lock:
            self.fields[uuid] = f

        async def on_update(event: Any) -> None:  # on viser's loop: keystrokes stay in order
            if event.client is None:  # we set it ourselves
                return
            self.typed(uuid, event.client)

        f.handle.on_update(on_update)
        return f

    def remove(self, f: Field) -> None:
        uuid = f.handle._impl.uuid
        with self._lock:
            self.fields.pop(uuid, None)
            self._pending.pop(uuid, None)

    def show(self, f: Field, value: Any, *, resend: bool = False) -> None:
        """Show ``value`` in the field (an accepted value; a draft of it is dropped).
        ``resend``: send it to every tab even if the server holds that text already (a tab
        whose last keystroke never arrived shows something else)."""
        uuid = f.handle._impl.uuid
        with self._lock:
            had_draft = self._pending.pop(uuid, None) is not None
            text = f.format(value)
            if f.handle.value != text:
                f.handle.value = text
            elif resend or had_draft:
                resend_value(f.handle)
            self.relabel(f)

    def restore(self, f: Field) -> None:
        """Put the engine's value back (in every tab)."""
        try:
            value = f.current()
        except Exception:  # the field's key is gone (a tree of another shape): nothing to show
            return
        self.show(f, value, resend=True)

    def relabel(self, f: Field) -> None:
        uuid = f.handle._impl.uuid
        with self._lock:
            label = f.label + f.marks() + (DRAFT_MARK if uuid in self._pending else "")
            if f.handle.label != label:
                f.handle.label = label

    def pending(self) -> dict[str, Any]:
        """uuid → what the draft holds (tests, status)."""
        with self._lock:
            return {u: d.text for u, d in self._pending.items()}

    # -- drafts --------------------------------------------------------------------------------

    def typed(self, uuid: str, client: Any) -> None:
        """A keystroke in field ``uuid``: it becomes (or stays) that tab's draft; the tab's
        drafts in other fields are committed (it left them)."""
        self.commit_client(client, keep=uuid)
        with self._lock:
            f = self.fields.get(uuid)
            if f is None:
                return
            self._pending[uuid] = _Draft(client, f.handle.value, time.monotonic())
            self.relabel(f)

    def discard(self, f: Field) -> None:
        """Drop a draft without committing it (its value was set another way)."""
        with self._lock:
            if self._pending.pop(f.handle._impl.uuid, None) is not None:
                self.relabel(f)

    def commit_client(self, client: Any, *, keep: str | None = None) -> None:
        """Commit every draft of this tab (but ``keep``'s): it is doing something else."""
        cid = getattr(client, "client_id", client)
        with self._lock:
            uuids = [
                u
                for u, d in self._pending.items()
                if u != keep and getattr(d.client, "client_id", d.client) == cid
            ]
        for u in uuids:
            self.commit(u)

    def commit(self, uuid: str) -> None:
        """Parse a field's draft and ask for it; an entry that does not parse is put back."""
        with self._lock:
            draft = self._pending.pop(uuid, None)
            f = self.fields.get(uuid)
        if draft is None or f is None:
            return
        raw = f.handle.value  # the latest any tab typed into it
        try:
            value = f.parse(raw)
        except EntryError as e:
            self.restore(f)
            kept = ""
            try:
                kept = f"; kept {f.format(f.current())}"
            except Exception:
                pass
            self.report(draft.client, f"refused: {f.name}: {e}{kept}", True)
            return
        self.relabel(f)
        try:
            same = value == f.current()
        except Exception:
            same = False
        if same:
            self.show(f, value, resend=True)  # nothing to ask; show it as the engine has it
            return
        f.commit(value, draft.client)

    def commit_idle(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        with self._lock:
            due = [u for u, d in self._pending.items() if now - d.at >= self.idle_s]
        for u in due:
            self.commit(u)

    # -- the idle clock ------------------------------------------------------------------------

    def start(self) -> None:
        def loop() -> None:
            while not self._stop.wait(0.2):
                try:
                    self.commit_idle()
                except Exception as e:  # keep the clock going; say what went wrong
                    self.report(None, f"error committing a typed value: {e}", True)

        self._thread = threading.Thread(target=loop, name="webapp-drafts", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
