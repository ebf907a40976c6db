"""The tuning's state, shared by every tab: what changed since the loaded preset, and the
history of edits with undo and redo.

The *baseline* is the preset last loaded (or saved, or uploaded). Each accepted tree that
the runner reports (a field, a slider, a gizmo, Find home pose, a revert) is one step of
the history, with the tree before and after it; a slider or gizmo dragged (edits of the
same keys from it within :data:`MERGE_S` of each other) is one step. Undo puts the tree before
the last step back, redo the one after; a new edit after an undo drops the steps that were
undone. Loading a preset starts a new history. Undo, redo and the resets run in the edit
worker, in order with every other edit (:class:`webapp.edits.Edits`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import viser

from engine.params import Leaf, Params, changed_keys, get_value, leaves
from engine.runner import Runner

from . import labels
from .edits import Edits
from .entry import format_number, format_numbers

MERGE_S = 1.5
"""drags of the same keys closer together than this are one step of the history [s]"""
DRAGGED = ("slider", "gizmo")
"""views whose edits come as a stream while the user drags"""
HISTORY = 200
"""steps kept for undo"""
RESET_BUTTONS = 12
"""changed keys that get a reset button of their own (Revert all does the rest)"""


def show_value(value: Any) -> str:
    """A leaf's value, short, for lists of changes."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, (int, float)):
        return format_number(value)
    if isinstance(value, tuple) and all(isinstance(x, (int, float)) for x in value):
        text = format_numbers(value)
        return text if len(text) <= 40 else text[:39] + "…"
    text = str(value) if not isinstance(value, tuple) else ":".join(map(str, value))
    return text if len(text) <= 40 else text[:39] + "…"


@dataclass
class Step:
    before: Params
    after: Params
    keys: tuple[str, ...]
    at: float
    """when it was last extended (monotonic) [s]"""
    view: str = ""
    """which view asked ('slider', 'gizmo', 'field', ...; '' for a whole tree)"""


class Tuning:
    """Baseline, changes and history of one dashboard (see the module)."""

    def __init__(
        self,
        runner: Runner,
        edits: Edits,
        *,
        name: str | None,
        baseline: Params,
    ) -> None:
        self.runner = runner
        self.edits = edits
        self.name = name
        """the preset the baseline came from (None: none, e.g. a --set tree)"""
        self.baseline = baseline
        self._current = runner.params
        self._undo: list[Step] = []
        self._redo: list[Step] = []
        self._replaying = False
        self._changed: tuple[Params, Params, list[str]] | None = None
        self._lock = threading.RLock()
        self.listeners: list[Callable[[], None]] = []
        """told when the changes or the history changed (any thread)"""

    # -- questions -----------------------------------------------------------------------------

    @property
    def dirty(self) -> bool:
        """Whether the tuning differs from the loaded preset."""
        return self.runner.params != self.baseline

    def changed_keys(self) -> list[str]:
        params, baseline = self.runner.params, self.baseline
        cached = self._changed
        if cached is None or cached[0] is not params or cached[1] is not baseline:
            cached = (params, baseline, changed_keys(baseline, params))
            self._changed = cached
        return list(cached[2])

    def changed(self, key: str, index: int | None = None) -> bool:
        """Whether ``key`` (element ``index`` of a list) differs from the baseline."""
        if key not in self.changed_keys():
            return False
        if index is None:
            return True
        try:
            now = get_value(self.runner.params, key)
        except Exception:
            return False
        try:
            then = get_value(self.baseline, key)
        except Exception:
            return True  # the baseline has no such key (a tree of another shape)
        if index is None:
            return now != then
        if not isinstance(now, tuple) or not isinstance(then, tuple) or len(now) != len(then):
            return True
        return index >= len(now) or now[index] != then[index]

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    # -- following the runner ------------------------------------------------------------------

    def on_params(self, params: Params) -> None:
        """Runner listener: every accepted tree is a step (or extends the last one)."""
        with self._lock:
            before, self._current = self._current, params
            if self._replaying or before == params:
                self._notify()
                return
            keys = tuple(changed_keys(before, params))
            now = time.monotonic()
            origin = self.edits.origin
            view = origin[1] if origin is not None else ""
            last = self._undo[-1] if self._undo else None
            dragged = view in DRAGGED and last is not None and last.view == view
            if dragged and last.keys == keys and now - last.at < MERGE_S:
                last.after, last.at = params, now
            else:
                self._undo.append(Step(before, params, keys, now, view))
                del self._undo[:-HISTORY]
            self._redo.clear()
        self._notify()

    def loaded(self, name: str | None, params: Params) -> None:
        """A preset was loaded (or uploaded): it is the new baseline; the history starts."""
        with self._lock:
            self.name, self.baseline, self._current = name, params, params
            self._undo.clear()
            self._redo.clear()
        self._notify()

    def saved(self, name: str, params: Params) -> None:
        """The tuning was saved as ``name``: that is the baseline now (the history stays)."""
        with self._lock:
            self.name, self.baseline = name, params
        self._notify()

    def _notify(self) -> None:
        for listener in list(self.listeners):
            listener()

    # -- actions (run them in the edit worker) --------------------------------------------------

    def _apply(self, params: Params) -> None:
        self._replaying = True
        try:
            self.runner.set_params(params)
        finally:
            self._replaying = False

    def undo(self) -> str:
        with self._lock:
            if not self._undo:
                return "nothing to undo"
            step = self._undo.pop()
            try:
                self._apply(step.before)
            except Exception:
                self._undo.append(step)
                raise
            self._redo.append(step)
            self._current = self.runner.params
        self._notify()
        return f"undone: {self.describe(step.keys, step.before)}"

    def redo(self) -> str:
        with self._lock:
            if not self._redo:
                return "nothing to redo"
            step = self._redo.pop()
            try:
                self._apply(step.after)
            except Exception:
                self._redo.append(step)
                raise
            self._undo.append(step)
            self._current = self.runner.params
        self._notify()
        return f"redone: {self.describe(step.keys, step.after)}"

    def revert_all(self) -> str:
        keys = self.changed_keys()
        if not keys:
            return f"nothing to revert: the tuning is {self._preset()} as loaded"
        self.runner.set_params(self.baseline)  # one step of the history (undo brings it back)
        return f"reverted {len(keys)} change{'s' * (len(keys) != 1)} to {self._preset()}"

    def reset_key(self, key: str) -> str:
        try:
            value = get_value(self.baseline, key)
        except Exception:
            return f"{key}: the loaded preset has no such key"
        self.runner.update(key, value)
        return f"{self.name_of(key)} back to {show_value(value)} ({self._preset()})"

    # -- words ---------------------------------------------------------------------------------

    def _preset(self) -> str:
        return f"preset {self.name}" if self.name else "the loaded tuning"

    def leaf(self, key: str) -> Leaf | None:
        for leaf in leaves(self.runner.params):
            if leaf.key == key:
                return leaf
        return None

    def name_of(self, key: str) -> str:
        leaf = self.leaf(key)
        return labels.base_label(leaf) if leaf is not None else key

    def describe(self, keys: tuple[str, ...], params: Params) -> str:
        if not keys:
            return "no change"
        if len(keys) > 3:
            return f"{len(keys)} values"
        parts = []
        for key in keys:
            try:
                parts.append(f"{self.name_of(key)} = {show_value(get_value(params, key))}")
            except Exception:
                parts.append(key)
        return ", ".join(parts)


class TuningView:
    """The top of the Tuning tab: what changed, a reset per change, undo, redo, revert all."""

    def __init__(
        self,
        server: viser.ViserServer,
        tuning: Tuning,
        edits: Edits,
        *,
        before_action: Callable[[Any], None] = lambda client: None,
    ) -> None:
        self.server = server
        self.tuning = tuning
        self.edits = edits
        self.before_action = before_action
        gui = server.gui
        self.actions = gui.add_button_group(
            "edits",
            ("↶ Undo", "↷ Redo", "Revert all"),
            hint="undo or redo the last edits (shared by every tab), or put every value back "
            "to the loaded preset's",
        )
        self.summary = gui.add_markdown("")
        self.folder = gui.add_folder("changed from the preset", expand_by_default=False)
        self._buttons: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._dirty = threading.Event()

        @self.actions.on_click
        def _(event: Any) -> None:
            self.before_action(event.client)
            choice = self.actions.value
            if choice.endswith("Undo"):
                edits.call(tuning.undo, client=event.client)
            elif choice.endswith("Redo"):
                edits.call(tuning.redo, client=event.client)
            else:
                edits.call(tuning.revert_all, client=event.client)

        tuning.listeners.append(self._dirty.set)
        self.refresh()

    def refresh_if_needed(self) -> None:
        """Redraw if anything changed since the last time (the update loop calls this)."""
        if self._dirty.is_set():
            self._dirty.clear()
            self.refresh()

    def refresh(self) -> None:
        tuning = self.tuning
        keys = tuning.changed_keys()
        name = f"`{tuning.name}`" if tuning.name else "the loaded tuning"
        undo = "undo" if tuning.can_undo else ""
        redo = "redo" if tuning.can_redo else ""
        can = " and ".join(x for x in (undo, redo) if x)
        can_text = f" ({can} available)" if can else ""
        if not keys:
            text = f"As {name}: no changes{can_text}."
        else:
            shown = []
            for key in keys[:8]:
                try:
                    then = show_value(get_value(tuning.baseline, key))
                except Exception:
                    then = "–"
                try:
                    now = show_value(get_value(tuning.runner.params, key))
                except Exception:
                    now = "–"
                shown.append(f"{tuning.name_of(key)}: {then} → {now}")
            more = f"; and {len(keys) - 8} more" if len(keys) > 8 else ""
            s = "s" if len(keys) != 1 else ""
            text = f"**{len(keys)} change{s}** from {name}{can_text}: " + "; ".join(shown) + more
            text = text.replace("|", "\\|")
        if self.summary.content != text:
            self.summary.content = text
        with self._lock:
            want = keys[:RESET_BUTTONS]
            for key in [k for k in self._buttons if k not in want]:
                self._buttons.pop(key).remove()
            for key in want:
                try:
                    then = show_value(get_value(tuning.baseline, key))
                except Exception:
                    continue
                text = f"↺ {tuning.name_of(key)} → {then}"
                button = self._buttons.get(key)
                if button is None:
                    with self.folder:
                        button = self.server.gui.add_button(
                            text, hint=f"{key}: back to the loaded preset's value"
                        )
                    button.on_click(self._reset(key))
                    self._buttons[key] = button
                elif button.label != text:
                    button.label = text
            self.folder.label = f"changed from the preset ({len(keys)})"

    def _reset(self, key: str) -> Callable[[Any], None]:
        def on_click(event: Any) -> None:
            self.before_action(event.client)
            self.edits.call(lambda: self.tuning.reset_key(key), client=event.client)

        return on_click
