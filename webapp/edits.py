"""The one thread that applies what users ask for, in the order they asked.

viser runs plain ``def`` callbacks in a thread pool, so two quick slider updates could reach
the engine out of order. GUI callbacks therefore only *record* a request here; one worker
thread applies them in order, coalescing a burst of updates to the same key (a slider being
dragged) into its latest value. A refused request (``ParamError``, a preset that cannot be
read, ...) is reported through ``report`` and changes nothing.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from engine.params import ParamError
from engine.params.tree import ParamErrors
from engine.runner import Runner

Report = Callable[[Any, str, bool], None]
"""report(client or None, message, is_error)"""


@dataclass
class _Set:
    key: str
    value: Any
    view: str
    """which view asked ('control', 'gizmo', ...): it is not echoed the value back"""
    client: Any
    on_refused: Callable[[], None] | None


@dataclass
class _Call:
    fn: Callable[[], str | None]
    """does the work; may return a message to show"""
    client: Any


class Edits:
    """Serialises parameter edits and commands for one :class:`Runner`."""

    def __init__(self, runner: Runner, report: Report) -> None:
        self.runner = runner
        self.report = report
        self._queue: queue.Queue[_Set | _Call | None] = queue.Queue()
        self._local = threading.local()
        self._thread = threading.Thread(target=self._loop, name="webapp-edits", daemon=True)
        self._idle = threading.Event()
        self._idle.set()
        self._thread.start()

    # -- recording (any thread) ----------------------------------------------------------------

    def set(
        self,
        key: str,
        value: Any,
        *,
        view: str = "control",
        client: Any = None,
        on_refused: Callable[[], None] | None = None,
    ) -> None:
        """Ask for ``key = value`` (validated by the runner when applied)."""
        self._idle.clear()
        self._queue.put(_Set(key, value, view, client, on_refused))

    def call(self, fn: Callable[[], str | None], *, client: Any = None) -> None:
        """Run ``fn`` in order with the edits (commands, preset loads, ...)."""
        self._idle.clear()
        self._queue.put(_Call(fn, client))

    def wait_idle(self, timeout: float = 5.0) -> bool:
        """Block until every recorded request has been applied (tests)."""
        return self._idle.wait(timeout)

    def stop(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=5.0)

    @property
    def origin(self) -> tuple[str, str] | None:
        """(key, view) of the edit being applied by *this* thread, else None."""
        return getattr(self._local, "origin", None)

    # -- applying (worker thread) --------------------------------------------------------------

    def _drain(self, first: _Set | _Call) -> list[_Set | _Call] | None:
        items: list[_Set | _Call] = [first]
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return items
            if item is None:
                return None
            last = items[-1]
            if isinstance(item, _Set) and isinstance(last, _Set) and item.key == last.key:
                items[-1] = item  # a slider being dragged: only its latest value matters
            else:
                items.append(item)

    def _loop(self) -> None:
        while True:
            first = self._queue.get()
            if first is None:
                return
            items = self._drain(first)
            for item in items or []:
                self._apply(item)
            if items is None:
                return
            if self._queue.empty():
                self._idle.set()

    def _apply(self, item: _Set | _Call) -> None:
        try:
            if isinstance(item, _Set):
                self._local.origin = (item.key, item.view)
                try:
                    pending = self.runner.update(item.key, item.value)
                finally:
                    self._local.origin = None
                if item.key in pending:
                    self.report(item.client, f"{item.key} applies at the next reset", False)
            else:
                message = item.fn()
                if message:
                    self.report(item.client, message, False)
        except ParamErrors as e:  # every bad key of a preset at once
            if isinstance(item, _Set) and item.on_refused is not None:
                item.on_refused()
            listed = "; ".join(str(x) for x in e.errors)
            self.report(item.client, f"refused: {len(e.errors)} bad entries: {listed}", True)
        except ParamError as e:
            if isinstance(item, _Set) and item.on_refused is not None:
                item.on_refused()
            where = f"{e.key}: " if e.key else ""
            self.report(item.client, f"refused: {where}{e.message}", True)
        except (FileExistsError, OSError, UnicodeDecodeError) as e:
            if isinstance(item, _Set) and item.on_refused is not None:
                item.on_refused()
            self.report(item.client, f"refused: {e}", True)
        except Exception as e:  # never let the worker die; say what happened
            if isinstance(item, _Set) and item.on_refused is not None:
                item.on_refused()
            self.report(item.client, f"error: {type(e).__name__}: {e}", True)
