"""GUI controls generated from the parameter tree (``engine.params.leaves``).

One table of metadata, many views: every leaf of :class:`~engine.params.Params` gets one
control, chosen from its type and metadata, in folders named after its key's sections.
Nothing here names an individual parameter.

A control's callback only records the user's request (:class:`webapp.edits.Edits`); the
runner validates it. A refused value is put back to the engine's current value.
"""

from __future__ import annotations

import contextlib
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import viser

from engine.params import Leaf, Params, changed_keys, get_value, leaves

from .edits import Edits

RESET_NOTE = "(applies on reset)"
_DECADES_FOR_NUMBER = 3.0
"""a range spanning this many decades or more gets a number input instead of a slider"""


# ----------------------------------------------------------------------------------------------
# Which widget for which leaf (pure functions, tested on their own)
# ----------------------------------------------------------------------------------------------


def _is_number(tp: Any) -> bool:
    return tp in (int, float)


def _tuple_item(tp: Any) -> tuple[Any, int | None] | None:
    """(item type, fixed length or None) of a tuple type, else None."""
    if typing.get_origin(tp) is not tuple:
        return None
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        return args[0], None
    return args[0], len(args)


def spans_decades(lo: float | None, hi: float | None) -> bool:
    return lo is not None and hi is not None and lo > 0 and hi / lo >= 10**_DECADES_FOR_NUMBER


LIST_SEPARATOR = ":"
"""how a list of strings (``robot.package_dirs``) is written in one text input, as in
ROS_PACKAGE_PATH"""


def widget_kind(leaf: Leaf) -> str:
    """'checkbox', 'dropdown', 'text', 'strings', 'slider', 'number', 'vector3' or
    'numbers'."""
    tp, meta = leaf.type, leaf.meta
    if tp is bool:
        return "checkbox"
    if tp is str:
        return "dropdown" if meta.choices else "text"
    if _is_number(tp):
        finite = meta.lo is not None and meta.hi is not None
        if finite and not spans_decades(meta.lo, meta.hi):
            return "slider"
        return "number"
    item = _tuple_item(tp)
    if item is not None and item[0] is str:
        return "strings"
    if item is not None and _is_number(item[0]):
        length = item[1] if item[1] is not None else len(leaf.value)
        return "vector3" if length == 3 else "numbers"
    raise TypeError(f"{leaf.key}: no control for type {tp!r}")


def slider_step(leaf: Leaf) -> float:
    """The leaf's own step, else a round step of about 1/200 of its range."""
    meta = leaf.meta
    if leaf.type is int:
        return max(1, int(meta.step or 1))
    if meta.step:
        return float(meta.step)
    assert meta.lo is not None and meta.hi is not None
    span = meta.hi - meta.lo
    return 10.0 ** math.floor(math.log10(span / 200.0)) if span > 0 else 0.01


def number_step(leaf: Leaf, value: float) -> float:
    """Step of a number input: the leaf's own, else about 1 % of the value (or the range)."""
    meta = leaf.meta
    if meta.step:
        return float(meta.step)
    ref = abs(value) or meta.hi or 1.0
    return 10.0 ** math.floor(math.log10(max(ref, 1e-12) / 100.0))


def hint(leaf: Leaf) -> str:
    """The leaf's key, doc, unit, range and whether it waits for a reset."""
    meta = leaf.meta
    parts = [f"{leaf.key}: {meta.doc}"]
    if meta.unit:
        parts.append(f"[{meta.unit}]")
    if meta.lo is not None or meta.hi is not None:
        lo = "−∞" if meta.lo is None else f"{meta.lo:g}"
        hi = "∞" if meta.hi is None else f"{meta.hi:g}"
        parts.append(f"range {lo} … {hi}")
    if meta.choices:
        parts.append("one of " + ", ".join(meta.choices))
    text = " ".join(parts)
    return f"{RESET_NOTE} {text}" if meta.reset else text


def label(leaf: Leaf) -> str:
    name = leaf.key.rsplit(".", 1)[-1]
    return f"{name} ↻" if leaf.meta.reset else name


def folder_path(key: str) -> tuple[str, ...]:
    """Folder labels of a key: its sections, a list index merged into its list's name
    (``planner.left.0.position`` → ``("planner", "left #0")``)."""
    parts = key.split(".")[:-1]
    out: list[str] = []
    for part in parts:
        if part.isdigit() and out:
            out[-1] = f"{out[-1]} #{part}"
        else:
            out.append(part)
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# Controls
# ----------------------------------------------------------------------------------------------


@dataclass
class Control:
    """The GUI view of one leaf."""

    leaf: Leaf
    kind: str
    handles: tuple[Any, ...]
    read: Callable[[], Any]
    """the value the GUI shows, in the tree's form"""
    write: Callable[[Any], None]
    """show a value (programmatically: callbacks see ``client is None`` and do nothing)"""

    @property
    def key(self) -> str:
        return self.leaf.key


def _as(tp: Any, value: Any) -> Any:
    return int(value) if tp is int else float(value)


def _make_control(gui: Any, leaf: Leaf) -> Control:
    kind = widget_kind(leaf)
    meta, value, name, tip = leaf.meta, leaf.value, label(leaf), hint(leaf)
    if kind == "checkbox":
        h = gui.add_checkbox(name, bool(value), hint=tip)
        return Control(leaf, kind, (h,), lambda: bool(h.value), lambda v: setattr(h, "value", v))
    if kind == "dropdown":
        h = gui.add_dropdown(name, tuple(meta.choices), initial_value=value, hint=tip)
        return Control(leaf, kind, (h,), lambda: h.value, lambda v: setattr(h, "value", v))
    if kind == "text":
        h = gui.add_text(name, str(value), hint=tip)
        return Control(leaf, kind, (h,), lambda: h.value, lambda v: setattr(h, "value", v))
    if kind == "strings":
        h = gui.add_text(name, LIST_SEPARATOR.join(value), hint=f"{tip} (separated by ':')")
        return Control(
            leaf,
            kind,
            (h,),
            lambda: tuple(x for x in h.value.split(LIST_SEPARATOR) if x),
            lambda v: setattr(h, "value", LIST_SEPARATOR.join(v)),
        )
    tp = leaf.type
    if kind == "slider":
        step = slider_step(leaf)
        h = gui.add_slider(
            name,
            min=_as(tp, meta.lo),
            max=_as(tp, meta.hi),
            step=_as(tp, step),
            initial_value=_as(tp, value),
            hint=tip,
        )
        return Control(
            leaf, kind, (h,), lambda: _as(tp, h.value), lambda v: setattr(h, "value", _as(tp, v))
        )
    if kind == "number":
        h = gui.add_number(
            name,
            _as(tp, value),
            min=None if meta.lo is None else _as(tp, meta.lo),
            max=None if meta.hi is None else _as(tp, meta.hi),
            step=_as(tp, slider_step(leaf) if tp is int else number_step(leaf, value)),
            hint=tip,
        )
        return Control(
            leaf, kind, (h,), lambda: _as(tp, h.value), lambda v: setattr(h, "value", _as(tp, v))
        )
    item_tp = _tuple_item(tp)[0]  # type: ignore[index]
    if kind == "vector3":
        lo = None if meta.lo is None else (float(meta.lo),) * 3
        hi = None if meta.hi is None else (float(meta.hi),) * 3
        step = meta.step or (slider_step(leaf) if lo is not None and hi is not None else None)
        h = gui.add_vector3(
            name, tuple(float(x) for x in value), min=lo, max=hi, step=step, hint=tip
        )
        return Control(
            leaf,
            kind,
            (h,),
            lambda: tuple(_as(item_tp, x) for x in h.value),
            lambda v: setattr(h, "value", tuple(float(x) for x in v)),
        )
    # 'numbers': one number input per element, in a folder named after the field
    with gui.add_folder(name, expand_by_default=False):
        hs = tuple(
            gui.add_number(
                f"[{i}]",
                _as(item_tp, x),
                min=None if meta.lo is None else _as(item_tp, meta.lo),
                max=None if meta.hi is None else _as(item_tp, meta.hi),
                step=number_step(leaf, x),
                hint=tip,
            )
            for i, x in enumerate(value)
        )

    def write(v: Any) -> None:
        for h, x in zip(hs, v, strict=True):
            h.value = _as(item_tp, x)

    return Control(leaf, kind, hs, lambda: tuple(_as(item_tp, h.value) for h in hs), write)


def _nowhere() -> contextlib.AbstractContextManager[None]:
    return contextlib.nullcontext()


@dataclass
class ParamControls:
    """Every tunable of the tree as a GUI control, kept in sync with the runner."""

    server: viser.ViserServer
    edits: Edits
    parent: Any = None
    """GUI container the controls live in (a tab), None for the panel's root"""
    expand: tuple[str, ...] = ("controller",)
    """top-level sections whose folder starts open"""
    extras: dict[str, Callable[[], None]] = field(default_factory=dict)
    """section name → adds more to that section's folder (called inside it after its
    controls, at every build)"""
    controls: dict[str, Control] = field(default_factory=dict)
    _tops: list[Any] = field(default_factory=list)
    _shown: Params | None = None

    def build(self, params: Params) -> None:
        """(Re)create the folders and controls for ``params``."""
        gui = self.server.gui
        for top in self._tops:
            top.remove()
        self._tops = []
        self.controls = {}
        folders: dict[tuple[str, ...], Any] = {}
        for leaf in leaves(params):
            path = folder_path(leaf.key)
            for depth in range(1, len(path) + 1):
                sub = path[:depth]
                if sub in folders:
                    continue
                with folders.get(sub[:-1], self.parent) or _nowhere():
                    folders[sub] = gui.add_folder(
                        sub[-1], expand_by_default=depth == 1 and sub[0] in self.expand
                    )
                if depth == 1:
                    self._tops.append(folders[sub])
            with folders.get(path, self.parent) or _nowhere():
                control = _make_control(gui, leaf)
            self._attach(control)
            self.controls[leaf.key] = control
        for name, add in self.extras.items():
            if (name,) in folders:
                with folders[(name,)]:
                    add()
        self._shown = params

    def _attach(self, control: Control) -> None:
        edits, key = self.edits, control.key

        def refused() -> None:
            control.write(get_value(edits.runner.params, key))

        async def on_update(event: Any) -> None:
            if event.client is None:  # we set it ourselves: nothing was asked
                return
            value = control.read()
            try:
                if value == get_value(edits.runner.params, key):
                    return
            except Exception:  # a key that the tree no longer has: let the runner say so
                pass
            edits.set(key, value, view="control", client=event.client, on_refused=refused)

        for h in control.handles:
            h.on_update(on_update)

    def fits(self, params: Params) -> bool:
        """Whether the controls have the shape of ``params``: the same keys and kinds of
        widget, and as many inputs as each list has values (else :meth:`show` rebuilds)."""
        keys = set()
        for leaf in leaves(params):
            keys.add(leaf.key)
            control = self.controls.get(leaf.key)
            if control is None or control.kind != widget_kind(leaf):
                return False
            if control.kind == "numbers" and len(control.handles) != len(leaf.value):
                return False
        return keys == set(self.controls)

    def show(self, params: Params) -> None:
        """Show ``params`` (an accepted tree), except on the view that asked for it; all of
        it: a tree of another shape (more impact points, another number of joints) gets
        new controls rather than a half-written view."""
        if self._shown is None:
            return
        if not self.fits(params):
            self.build(params)
            return
        origin = self.edits.origin
        for key in changed_keys(self._shown, params):
            if origin == (key, "control"):
                continue  # the user's own control already shows what they asked for
            control = self.controls.get(key)
            if control is not None:
                control.write(get_value(params, key))
        self._shown = params
