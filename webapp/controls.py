"""GUI controls generated from the parameter tree (``engine.params``).

One table of metadata, many views: every leaf of :class:`~engine.params.Params` gets one
control, chosen from its type and metadata, in folders named after its sections (human
labels from :mod:`webapp.labels`; each section's ``advanced`` fields in an "advanced"
sub-folder, closed). Nothing here names an individual parameter.

* Numbers, vectors, lists and text are **typed** into text fields that act only when
  committed (Enter, leaving the field, a pause: :mod:`webapp.entry`); scientific notation
  is welcome. A bounded number also gets a slider under its field that acts while dragged
  — on a log₁₀ scale where its range spans decades.
* Checkboxes and dropdowns act when changed.

All the fields sit in one viser form (Enter submits it). A control's callback only records
the user's request (:class:`webapp.edits.Edits`); the runner validates it, and a refused
value is put back to the engine's value in every tab. When the tree changes shape (another
number of impact points, of joints, of held joints), only the controls whose keys come or go
are built or removed: every other folder stays as open or closed as the user left it.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import viser

from engine.params import Leaf, Params, get_value, leaves

from . import labels
from .edits import Edits
from .entry import Drafts, Field, format_number, parse_number

RESET_NOTE = "(applies on reset)"
CHANGED_MARK = " •"
"""appended to the label of a control whose value differs from the loaded preset's"""
_DECADES_FOR_LOG = 3.0
"""a range spanning this many decades or more gets a log₁₀ slider"""
SLIDER_HINT = "drag: "
"""a slider's hint starts so (then the key), so that hints starting with the key find the
field"""
LIST_SEPARATOR = ":"
"""how a list of strings (``robot.package_dirs``) is written in one text field, as in
ROS_PACKAGE_PATH"""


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
    return lo is not None and hi is not None and lo > 0 and hi / lo >= 10**_DECADES_FOR_LOG


def widget_kind(leaf: Leaf) -> str:
    """'checkbox', 'dropdown', 'text', 'strings', 'number', 'vector3' or 'numbers'."""
    tp, meta = leaf.type, leaf.meta
    if tp is bool:
        return "checkbox"
    if tp is str:
        return "dropdown" if meta.choices else "text"
    if _is_number(tp):
        return "number"
    item = _tuple_item(tp)
    if item is not None and item[0] is str:
        return "strings"
    if item is not None and _is_number(item[0]):
        length = item[1] if item[1] is not None else len(leaf.value)
        return "vector3" if length == 3 and item[1] == 3 else "numbers"
    raise TypeError(f"{leaf.key}: no control for type {tp!r}")


@dataclass(frozen=True)
class SliderSpec:
    """A slider for a bounded number: linear, or over log₁₀ of the value."""

    log: bool
    min: float
    max: float
    step: float
    marks: tuple[tuple[float, str], ...] | None
    """None: viser's own (the ends)"""

    def to_slider(self, value: float) -> float:
        if not self.log:
            return min(max(value, self.min), self.max)
        return min(max(math.log10(max(value, 10.0**self.min)), self.min), self.max)

    def from_slider(self, x: float, integer: bool) -> float | int:
        if not self.log:
            return round(x) if integer else round(x, 10)
        v = 10.0**x
        digits = 2 - math.floor(math.log10(v))  # three significant digits
        return round(v) if integer else round(v, digits)


def decade_label(k: int) -> str:
    """10**k as a mark: 0.01, 0.1, 1, 10, 100, 1000, then 1e4, 1e5, ... (and 1e-3, ...)."""
    return format_number(10.0**k) if -2 <= k <= 3 else f"1e{k}"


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


def slider_spec(leaf: Leaf) -> SliderSpec | None:
    """The slider under a number's field, or None (unbounded numbers are typed only)."""
    meta = leaf.meta
    if widget_kind(leaf) != "number" or meta.lo is None or meta.hi is None or meta.hi <= meta.lo:
        return None
    if spans_decades(meta.lo, meta.hi):
        lo, hi = math.log10(meta.lo), math.log10(meta.hi)
        decades = list(range(math.ceil(lo), math.floor(hi) + 1))
        every = max(1, math.ceil((len(decades) - 1) / 4))
        marks = tuple((float(k), decade_label(k)) for k in decades[::every])
        return SliderSpec(True, lo, hi, 0.01, marks)
    step = slider_step(leaf)
    return SliderSpec(False, float(meta.lo), float(meta.hi), float(step), None)


def number_step(leaf: Leaf, value: float) -> float:
    """Step of a number box: the leaf's own, else about 1 % of the value (or the range)."""
    meta = leaf.meta
    if leaf.type is int or _tuple_item(leaf.type) == (int, None):
        return 1
    if meta.step:
        return float(meta.step)
    ref = abs(value) or meta.hi or 1.0
    return 10.0 ** math.floor(math.log10(max(ref, 1e-12) / 100.0))


TYPED = " (typed)"
"""a scalar's text field: its hint starts with the key and this (the slider's with the key
and ':', like every other control's)"""


def typed_hint(leaf: Leaf) -> str:
    """The hint of a number's text field."""
    return (
        f"{leaf.key}{TYPED}: type a value (e.g. 40, 2.5e-3, 1e5), then Enter. "
        + hint(leaf).split(": ", 1)[1]
    )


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
    kind = widget_kind(leaf)
    if kind in ("vector3", "numbers", "text", "strings"):
        parts.append("— type, then Enter")
    text = " ".join(parts)
    return f"{RESET_NOTE} {text}" if meta.reset else text


def label(leaf: Leaf) -> str:
    return labels.label(leaf)


def folder_path(key: str) -> tuple[str, ...]:
    """Folder labels of a key's sections, a list index merged into its list's name
    (``planner.left.0.position`` → ``("planner", "left #0")``): the raw structure; the
    labels shown are :mod:`webapp.labels`'."""
    parts = key.split(".")[:-1]
    out: list[str] = []
    for part in parts:
        if part.isdigit() and out:
            out[-1] = f"{out[-1]} #{part}"
        else:
            out.append(part)
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# The layout: folders and controls, in the tree's order
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _FolderSpec:
    id: str
    """dotted prefix of the keys inside ("planner.left.0", "controller.advanced")"""
    label: str
    parent: str
    """"" for the form itself"""
    order: float
    expand: bool


@dataclass(frozen=True)
class _LeafSpec:
    leaf: Leaf
    parent: str
    order: float


ADVANCED_ORDER = 1000.0
EXTRAS_ORDER = 1001.0


def layout(
    params: Params, *, expand: tuple[str, ...] = ("controller",)
) -> tuple[list[_FolderSpec], list[_LeafSpec]]:
    """Every folder (parents first) and leaf of a tree, with their containers and orders."""
    folders: list[_FolderSpec] = []
    out: list[_LeafSpec] = []
    seen: set[str] = set()

    def folder(spec: _FolderSpec) -> None:
        if spec.id not in seen:
            seen.add(spec.id)
            folders.append(spec)

    def walk(obj: Any, path: str, parent: str) -> None:
        hints = typing.get_type_hints(type(obj))
        for idx, f in enumerate(dataclasses.fields(obj)):
            key = f"{path}.{f.name}" if path else f.name
            value = getattr(obj, f.name)
            tp = hints[f.name]
            meta = f.metadata.get("meta")
            if dataclasses.is_dataclass(value):
                folder(
                    _FolderSpec(
                        key, labels.folder_label(f.name), parent, idx, key in expand and not path
                    )
                )
                walk(value, key, key)
            elif typing.get_origin(tp) is tuple and dataclasses.is_dataclass(
                typing.get_args(tp)[0]
            ):
                section = path.split(".", 1)[0] if path else f.name
                for i, v in enumerate(value):
                    fid = f"{key}.{i}"
                    folder(
                        _FolderSpec(
                            fid,
                            labels.list_folder_label(section, f.name, i),
                            parent,
                            idx + (i + 1) / 1000.0,
                            False,
                        )
                    )
                    walk(v, fid, fid)
            else:
                leaf = Leaf(key, value, tp, meta)
                where = parent
                if meta.advanced:
                    where = f"{parent}.{labels.ADVANCED}" if parent else labels.ADVANCED
                    folder(_FolderSpec(where, labels.ADVANCED, parent, ADVANCED_ORDER, False))
                out.append(_LeafSpec(leaf, where, float(idx)))

    walk(params, "", "")
    return folders, out


# ----------------------------------------------------------------------------------------------
# Controls
# ----------------------------------------------------------------------------------------------


@dataclass
class Control:
    """The GUI view of one leaf: its handles, its typed fields, its slider."""

    leaf: Leaf
    kind: str
    handles: tuple[Any, ...]
    """every input handle (messages about a handle name its control's key)"""
    fields: tuple[Field, ...] = ()
    slider: Any = None
    spec: SliderSpec | None = None
    container: Any = None
    """the control's own folder (a per-joint list), removed with it"""
    base_labels: tuple[str, ...] = ()
    """labels of ``handles`` without marks (checkbox, dropdown, a list's folder)"""

    @property
    def key(self) -> str:
        return self.leaf.key


def _as(tp: Any, value: Any) -> Any:
    return int(value) if tp is int else float(value)


def _fmt(value: Any) -> str:
    return format_number(value)


@dataclass
class ParamControls:
    """Every tunable of the tree as a GUI control, kept in sync with the runner."""

    server: viser.ViserServer
    edits: Edits
    drafts: Drafts
    parent: Any = None
    """GUI container the controls live in (a tab), None for the panel's root"""
    expand: tuple[str, ...] = ("controller",)
    """top-level sections whose folder starts open"""
    extras: dict[str, Callable[[], None]] = field(default_factory=dict)
    """section name → adds more to that section's folder (called inside it after its
    controls, once)"""
    changed: Callable[[str, int | None], bool] = lambda key, index: False
    """whether a key (element ``index`` of a list) differs from the loaded preset's"""
    controls: dict[str, Control] = field(default_factory=dict)
    folders: dict[str, Any] = field(default_factory=dict)
    form: Any = None
    _shown: Params | None = None

    # -- building ------------------------------------------------------------------------------

    def build(self, params: Params) -> None:
        """Create the form, the folders and the controls for ``params`` (once)."""
        gui = self.server.gui
        with self.parent or _nowhere():
            self.form = gui.add_form(None)

        @self.form.on_submit
        async def _(event: Any) -> None:  # Enter in a field: commit this tab's drafts
            if event.client is not None:
                self.drafts.commit_client(event.client)

        self._sync(params)
        for name, add in self.extras.items():
            holder = self.folders.get(name)
            if holder is not None:
                with holder:
                    add()
        self._shown = params

    def _container(self, fid: str) -> Any:
        return self.folders[fid] if fid else self.form

    def _sync(self, params: Params) -> None:
        """Make the folders and controls those of ``params``' shape; keep what fits."""
        gui = self.server.gui
        folders, specs = layout(params, expand=self.expand)
        wanted = {f.id for f in folders}
        for fid in sorted(set(self.folders) - wanted, key=len):
            handle = self.folders.pop(fid, None)
            if handle is not None and not handle._impl.removed:
                handle.remove()  # with everything in it
        keys = {s.leaf.key: s for s in specs}
        for key in list(self.controls):
            spec = keys.get(key)
            control = self.controls[key]
            if spec is None or not self._fits(control, spec.leaf):
                self._remove(control)
        for f in folders:
            if f.id in self.folders:
                continue
            with self._container(f.parent):
                self.folders[f.id] = gui.add_folder(
                    f.label, expand_by_default=f.expand, order=f.order
                )
        for spec in specs:
            if spec.leaf.key in self.controls:
                continue
            with self._container(spec.parent):
                control = self._make(spec.leaf, spec.order)
            self.controls[spec.leaf.key] = control
        self.refresh_marks()

    @staticmethod
    def _fits(control: Control, leaf: Leaf) -> bool:
        if control.kind != widget_kind(leaf):
            return False
        if control.kind == "numbers" and len(control.fields) != len(leaf.value):
            return False
        return not any(h._impl.removed for h in control.handles)

    def _remove(self, control: Control) -> None:
        self.controls.pop(control.key, None)
        for f in control.fields:
            self.drafts.remove(f)
        for h in (*control.handles, control.container):
            if h is not None and not h._impl.removed:
                h.remove()

    # -- one control ---------------------------------------------------------------------------

    def _field(self, leaf: Leaf, handle: Any, name: str, text_label: str, index: int | None,
               parse: Callable[[Any], Any], fmt: Callable[[Any], Any]) -> Field:  # fmt: skip
        key = leaf.key
        edits = self.edits

        def current() -> Any:
            value = get_value(edits.runner.params, key)
            return value[index] if index is not None else value

        def commit(value: Any, client: Any) -> None:
            if index is not None:  # one element of a list: the whole list is asked for
                whole = list(get_value(edits.runner.params, key))
                whole[index] = value
                value = tuple(whole)
            edits.set(key, value, view="field", client=client, on_refused=lambda: restore())

        def marks() -> str:
            return CHANGED_MARK if self.changed(key, index) else ""

        f = Field(handle, name, text_label, parse, fmt, current, commit, marks)

        def restore() -> None:
            self.drafts.restore(f)

        return self.drafts.add(f)

    def _make(self, leaf: Leaf, order: float) -> Control:
        gui = self.server.gui
        kind = widget_kind(leaf)
        meta, value, name, tip = leaf.meta, leaf.value, label(leaf), hint(leaf)
        edits, key = self.edits, leaf.key
        if kind in ("checkbox", "dropdown"):
            if kind == "checkbox":
                h = gui.add_checkbox(name, bool(value), hint=tip, order=order)
            else:
                h = gui.add_dropdown(
                    name, tuple(meta.choices), initial_value=value, hint=tip, order=order
                )
            control = Control(leaf, kind, (h,), base_labels=(name,))

            async def on_update(event: Any) -> None:
                if event.client is None:
                    return
                self.drafts.commit_client(event.client)
                if h.value == get_value(edits.runner.params, key):
                    return
                edits.set(
                    key,
                    h.value,
                    view="control",
                    client=event.client,
                    on_refused=lambda: self._write(control, get_value(edits.runner.params, key)),
                )

            h.on_update(on_update)
            return control

        if kind in ("text", "strings"):
            if kind == "text":
                parse: Callable[[str], Any] = str
                fmt: Callable[[Any], str] = str
            else:

                def parse(text: str) -> tuple[str, ...]:
                    return tuple(x.strip() for x in text.split(LIST_SEPARATOR) if x.strip())

                def fmt(v: Any) -> str:
                    return LIST_SEPARATOR.join(v)

                tip = f"{tip} (separated by '{LIST_SEPARATOR}')"
            h = gui.add_text(name, fmt(value), hint=tip, order=order)
            f = self._field(leaf, h, key, name, None, parse, fmt)
            return Control(leaf, kind, (h,), fields=(f,))

        if kind == "number":
            integer = leaf.type is int
            what = "a whole number" if integer else "a number"

            def parse_scalar(text: Any) -> Any:
                return parse_number(text, integer=integer, what=what)

            h = gui.add_text(name, _fmt(value), hint=typed_hint(leaf), order=order)
            f = self._field(leaf, h, key, name, None, parse_scalar, _fmt)
            spec = slider_spec(leaf)
            if spec is None:
                return Control(leaf, kind, (h,), fields=(f,))
            step = 1 if integer and not spec.log else spec.step
            s = gui.add_slider(
                "",
                min=_as(leaf.type, spec.min) if not spec.log else spec.min,
                max=_as(leaf.type, spec.max) if not spec.log else spec.max,
                step=step,
                initial_value=(
                    _as(leaf.type, spec.to_slider(float(value)))
                    if not spec.log
                    else spec.to_slider(float(value))
                ),
                marks=spec.marks,
                hint=tip + (" — the slider is log₁₀ of the value" if spec.log else " — drag"),
                order=order + 0.5,
            )
            control = Control(leaf, kind, (s, h), fields=(f,), slider=s, spec=spec)

            async def on_slide(event: Any) -> None:
                if event.client is None:
                    return
                self.drafts.commit_client(event.client)
                self.drafts.discard(f)
                v = spec.from_slider(float(s.value), integer)
                if v == get_value(edits.runner.params, key):
                    return
                edits.set(
                    key,
                    v,
                    view="slider",
                    client=event.client,
                    on_refused=lambda: self._write(control, get_value(edits.runner.params, key)),
                )

            s.on_update(on_slide)
            return control

        item_tp = _tuple_item(leaf.type)[0]  # type: ignore[index]
        integer = item_tp is int
        lo = None if meta.lo is None else _as(item_tp, meta.lo)
        hi = None if meta.hi is None else _as(item_tp, meta.hi)
        if kind == "vector3":

            def parse_vec(v: Any) -> tuple:
                return tuple(_as(item_tp, x) for x in v)

            def fmt_vec(v: Any) -> tuple:
                return tuple(float(x) for x in v)

            h = gui.add_vector3(
                name,
                fmt_vec(value),
                min=None if lo is None else (float(lo),) * 3,
                max=None if hi is None else (float(hi),) * 3,
                step=meta.step or (slider_step(leaf) if None not in (lo, hi) else 0.001),
                hint=tip,
                order=order,
            )
            f = self._field(leaf, h, key, name, None, parse_vec, fmt_vec)
            return Control(leaf, kind, (h,), fields=(f,))

        # 'numbers': one number box per element, in a folder named after the field
        def parse_item(v: Any) -> Any:
            return _as(item_tp, v)

        def fmt_item(v: Any) -> Any:
            return _as(item_tp, v)

        folder = gui.add_folder(name, expand_by_default=False, order=order)
        hs, fs = [], []
        with folder:
            for i, x in enumerate(value):
                text_label = labels.element_label(leaf, i)
                h = gui.add_number(
                    text_label,
                    _as(item_tp, x),
                    min=lo,
                    max=hi,
                    step=_as(item_tp, meta.step or number_step(leaf, x)),
                    hint=tip,
                    order=float(i),
                )
                hs.append(h)
                fs.append(self._field(leaf, h, f"{key}.{i}", text_label, i, parse_item, fmt_item))
        return Control(
            leaf, kind, tuple(hs), fields=tuple(fs), container=folder, base_labels=(name,)
        )

    # -- showing values ------------------------------------------------------------------------

    def _write(self, control: Control, value: Any, *, skip: str | None = None) -> None:
        """Show ``value`` in every view of ``control`` but ``skip``'s (the one that asked)."""
        kind = control.kind
        if kind in ("checkbox", "dropdown"):
            if skip != "control":
                control.handles[0].value = value
            return
        if kind == "numbers":
            for f, x in zip(control.fields, value, strict=False):
                self.drafts.show(f, x)
            return
        self.drafts.show(control.fields[0], value, resend=skip == "field")
        if control.slider is not None and skip != "slider" and control.spec is not None:
            x = control.spec.to_slider(float(value))
            if not control.spec.log:
                x = _as(control.leaf.type, x)
            if control.slider.value != x:
                control.slider.value = x

    def fits(self, params: Params) -> bool:
        """Whether the controls have the shape of ``params`` (else :meth:`show` adds and
        removes what differs)."""
        keys = set()
        for leaf in leaves(params):
            keys.add(leaf.key)
            control = self.controls.get(leaf.key)
            if control is None or not self._fits(control, leaf):
                return False
        return keys == set(self.controls)

    def show(self, params: Params) -> None:
        """Show ``params`` (an accepted tree) in every view but the one that asked for it;
        a tree of another shape first gets the controls it lacks (and loses the others)."""
        if self._shown is None:
            return
        if not self.fits(params):
            self._sync(params)
        origin = self.edits.origin
        old = {leaf.key: leaf.value for leaf in leaves(self._shown)}
        for leaf in leaves(params):
            control = self.controls.get(leaf.key)
            if control is None or old.get(leaf.key, _MISSING) == leaf.value:
                continue
            skip = origin[1] if origin is not None and origin[0] == leaf.key else None
            self._write(control, leaf.value, skip=skip)
        self._shown = params
        self.refresh_marks()

    def refresh_marks(self) -> None:
        """Mark every control whose value differs from the loaded preset's."""
        for control in list(self.controls.values()):
            if control.kind in ("checkbox", "dropdown"):
                mark = CHANGED_MARK if self.changed(control.key, None) else ""
                text = control.base_labels[0] + mark
                if control.handles[0].label != text:
                    control.handles[0].label = text
                continue
            for f in control.fields:
                self.drafts.relabel(f)
            if control.container is not None:
                mark = CHANGED_MARK if self.changed(control.key, None) else ""
                text = control.base_labels[0] + mark
                if control.container.label != text:
                    control.container.label = text

    def field_of(self, key: str, index: int | None = None) -> Field:
        """The typed field of a key (element ``index`` of a list)."""
        control = self.controls[key]
        return control.fields[index or 0]


_MISSING = object()


def _nowhere() -> Any:
    import contextlib

    return contextlib.nullcontext()
