"""Typed-tree machinery: frozen dataclasses whose fields carry their documentation, unit and
range, and everything derived from them — JSON (de)serialisation with validation, dotted keys,
the list of leaves that the dashboard and the CLI show.

Nothing here names a parameter; the schema (``engine.params.schema``) does. A section may
define ``check(self, key)`` for rules across its own fields; :func:`from_dict` calls it after
the fields are converted, with ``key`` the section's dotted path.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from ..bounds import MAX_JSON_DEPTH, MAX_PRESET_BYTES


class ParamError(ValueError):
    """A parameter value or preset is invalid. ``key`` is the dotted path of the bad entry."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key or '<root>'}: {message}")
        self.key = key
        self.message = message


class ParamErrors(ParamError):
    """Several invalid entries at once, from :func:`from_dict_all`: ``errors`` lists each one
    (a :class:`ParamError` naming its key); ``key`` and ``message`` are the first's, so code
    that handles one error still shows something true."""

    def __init__(self, errors: list[ParamError]) -> None:
        if not errors:
            raise ValueError("ParamErrors needs at least one error")
        self.errors = list(errors)
        first = self.errors[0]
        more = len(self.errors) - 1
        message = first.message + (f" (and {more} more)" if more else "")
        super().__init__(first.key, message)

    def __str__(self) -> str:
        return "; ".join(str(e) for e in self.errors)


@dataclass(frozen=True)
class Meta:
    """What the tree knows about one field besides its type and default."""

    doc: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    step: float | None = None
    choices: tuple[str, ...] | None = None
    reset: bool = False
    """The change takes effect at the next reset (it rebuilds the world)."""
    length: int | None = None
    """Fixed length of a list of numbers."""
    max_length: int | None = None
    """Longest list allowed (lists without a fixed length)."""
    advanced: bool = False
    """Rarely changed: the dashboard folds it away under "advanced"."""
    min_length: int = 1
    """Fewest entries of a list of sections (0: it may be empty)."""


def param(
    default: Any,
    doc: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    step: float | None = None,
    choices: tuple[str, ...] | None = None,
    reset: bool = False,
    length: int | None = None,
    max_length: int | None = None,
    advanced: bool = False,
    min_length: int = 1,
) -> Any:
    """A field of the tree with its metadata (see :class:`Meta`)."""
    meta = Meta(doc, unit, lo, hi, step, choices, reset, length, max_length, advanced, min_length)
    if isinstance(default, (list, tuple)) and not isinstance(default, str):
        return field(default=tuple(default), metadata={"meta": meta})
    if dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata={"meta": meta})
    return field(default=default, metadata={"meta": meta})


def section(cls: type, doc: str) -> Any:
    """A field holding a whole section (a dataclass with its defaults)."""
    return field(default_factory=cls, metadata={"meta": Meta(doc)})


_HINTS: dict[type, dict[str, Any]] = {}
_INDEX = re.compile(r"^(0|[1-9][0-9]*)$")


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _meta(f: dataclasses.Field) -> Meta:
    return f.metadata.get("meta", Meta(""))


def _join(path: str, name: str | int) -> str:
    return f"{path}.{name}" if path else str(name)


# ----------------------------------------------------------------------------------------------
# To JSON
# ----------------------------------------------------------------------------------------------


def to_dict(obj: Any) -> Any:
    """A JSON-ready copy of a tree (or subtree)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(x) for x in obj]
    return obj


def _format(obj: Any, indent: int) -> str:
    pad = "  " * indent
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{pad}  {json.dumps(k)}: {_format(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(obj, list):
        if all(not isinstance(x, (dict, list)) for x in obj):
            return json.dumps(obj)  # a vector stays on one line
        items = [f"{pad}  {_format(v, indent + 1)}" for v in obj]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(obj, ensure_ascii=False)


def to_json(tree: Any) -> str:
    """The tree as JSON text (vectors on one line)."""
    return _format(to_dict(tree), 0) + "\n"


# ----------------------------------------------------------------------------------------------
# From JSON, validated
# ----------------------------------------------------------------------------------------------


def _check_number(key: str, value: Any, meta: Meta, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(key, f"expected a number, got {_short(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ParamError(key, f"must be a finite number, got {value!r}")
    if integer:
        if isinstance(value, float) and not value.is_integer():
            raise ParamError(key, f"expected an integer, got {value!r}")
        value = int(value)
    if meta.lo is not None and value < meta.lo:
        raise ParamError(key, f"{value!r} is below the minimum {meta.lo:g} {meta.unit}".rstrip())
    if meta.hi is not None and value > meta.hi:
        raise ParamError(key, f"{value!r} is above the maximum {meta.hi:g} {meta.unit}".rstrip())
    return value if integer else float(value)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert(
    key: str, tp: Any, value: Any, meta: Meta, default: Any, errors: list | None = None
) -> Any:
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, key, base=default, errors=errors)
    if typing.get_origin(tp) is tuple:
        if not isinstance(value, (list, tuple)):
            raise ParamError(key, f"expected a list, got {_short(value)}")
        args = typing.get_args(tp)
        item = args[0]
        variable = len(args) == 2 and args[1] is Ellipsis
        length = meta.length if variable else len(args)
        if length is not None and len(value) != length:
            raise ParamError(key, f"expected {length} values, got {len(value)}")
        if meta.max_length is not None and len(value) > meta.max_length:
            raise ParamError(key, f"at most {meta.max_length} entries, got {len(value)}")
        if dataclasses.is_dataclass(item):
            if len(value) < meta.min_length:
                n = meta.min_length
                least = "one entry" if n == 1 else f"{n} entries"
                raise ParamError(key, f"needs at least {least}")
            defaults = default if isinstance(default, tuple) and default else (item(),)
            return tuple(
                from_dict(
                    item,
                    v,
                    _join(key, i),
                    base=defaults[min(i, len(defaults) - 1)],
                    errors=errors,
                )
                for i, v in enumerate(value)
            )
        if item is str:
            return tuple(_convert(_join(key, i), str, v, meta, None) for i, v in enumerate(value))
        return tuple(
            _check_number(_join(key, i), v, meta, item is int) for i, v in enumerate(value)
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamError(key, f"expected true or false, got {_short(value)}")
        return value
    if tp is int or tp is float:
        return _check_number(key, value, meta, tp is int)
    if tp is str:
        if not isinstance(value, str):
            raise ParamError(key, f"expected a string, got {_short(value)}")
        if meta.choices is not None and value not in meta.choices:
            raise ParamError(key, f"{_short(value)} is not one of {', '.join(meta.choices)}")
        if len(value) > 4096:
            raise ParamError(key, f"at most 4096 characters, got {len(value)}")
        return value
    raise ParamError(key, f"unsupported type {tp!r}")


def from_dict(
    cls: type,
    data: Any,
    path: str = "",
    *,
    base: Any = None,
    errors: list[ParamError] | None = None,
) -> Any:
    """Build a validated tree of ``cls`` from JSON data.

    Missing keys take their values from ``base`` (the defaults when None); unknown keys,
    wrong types and out-of-range values raise :class:`ParamError` naming the key — the first
    one met. With an ``errors`` list, every bad entry is appended to it instead and keeps
    its value from ``base``, so that one pass finds them all (:func:`from_dict_all`).
    """
    base = base if base is not None else cls()

    def bad(e: ParamError) -> None:
        if errors is None:
            raise e
        errors.append(e)

    if not isinstance(data, dict):
        bad(ParamError(path, f"expected an object, got {type(data).__name__}"))
        return base
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    for k in data:
        if k not in names:
            bad(
                ParamError(
                    _join(path, _short(k) if not isinstance(k, str) else k[:60]),
                    f"unknown key (allowed: {', '.join(sorted(names))})",
                )
            )
    hints = _hints(cls)
    values = {}
    for f in fields:
        key = _join(path, f.name)
        current = getattr(base, f.name)
        values[f.name] = current
        if f.name in data:
            try:
                values[f.name] = _convert(
                    key, hints[f.name], data[f.name], _meta(f), current, errors
                )
            except ParamError as e:
                bad(e)
    tree = cls(**values)
    check = getattr(tree, "check", None)
    if check is not None:
        try:
            check(path)
        except ParamError as e:
            bad(e)
    return tree


def from_dict_all(cls: type, data: Any, path: str = "", *, base: Any = None) -> Any:
    """:func:`from_dict` that reports every bad entry at once: raises :class:`ParamErrors`
    listing each (in the tree's order), or returns the validated tree."""
    errors: list[ParamError] = []
    tree = from_dict(cls, data, path, base=base, errors=errors)
    if errors:
        raise ParamErrors(errors)
    return tree


def json_depth_ok(data: Any, limit: int) -> bool:
    """Whether ``data`` nests no deeper than ``limit`` (iterative: no recursion)."""
    stack = [(data, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, (dict, list)):
            if depth > limit:
                return False
            children = obj.values() if isinstance(obj, dict) else obj
            stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return True


def parse_json(text: str | bytes, source: str = "preset") -> Any:
    """JSON text → data, within the size and depth bounds (``engine.bounds``)."""
    if len(text) > MAX_PRESET_BYTES:
        raise ParamError(
            "", f"{source} is {len(text)} bytes; a preset may have at most {MAX_PRESET_BYTES}"
        )
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParamError("", f"{source} is not valid JSON: {e}") from None
    except UnicodeDecodeError as e:
        raise ParamError("", f"{source} is not UTF-8 text: {e}") from None
    except RecursionError:
        raise ParamError("", f"{source} nests deeper than {MAX_JSON_DEPTH} levels") from None
    if not json_depth_ok(data, MAX_JSON_DEPTH):
        raise ParamError("", f"{source} nests deeper than {MAX_JSON_DEPTH} levels")
    return data


# ----------------------------------------------------------------------------------------------
# Dotted keys
# ----------------------------------------------------------------------------------------------


def _index(key: str, part: str, size: int) -> int:
    if not _INDEX.match(part):
        raise ParamError(key, f"{part!r} is not a list index (0, 1, 2, ...)")
    i = int(part)
    if i >= size:
        raise ParamError(key, f"no index {i} (the list has {size} entries)")
    return i


def get_value(tree: Any, key: str) -> Any:
    """The value at a dotted key (list indices as non-negative numbers)."""
    obj = tree
    for part in key.split("."):
        if dataclasses.is_dataclass(obj):
            if part not in {f.name for f in dataclasses.fields(obj)}:
                raise ParamError(key, f"no such key {part!r}")
            obj = getattr(obj, part)
        elif isinstance(obj, tuple):
            obj = obj[_index(key, part, len(obj))]
        else:
            raise ParamError(key, "is not a section")
    return obj


def with_value(tree: Any, key: str, value: Any) -> Any:
    """A new validated tree with ``key`` set to ``value``."""
    get_value(tree, key)  # the key must exist
    data = to_dict(tree)
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = to_dict(value)
    else:
        node[last] = to_dict(value)
    return from_dict(type(tree), data)


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"a.b=3"`` → ``("a.b", 3)``; the value is JSON when it parses, a string otherwise."""
    if "=" not in text:
        raise ParamError(text[:60], "expected dotted.key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = parse_json(raw, source=f"the value of {key}")
    except ParamError as e:
        if "deeper" in e.message or "bytes" in e.message:
            raise ParamError(key, e.message) from None
        value = raw
    return key, value


# ----------------------------------------------------------------------------------------------
# Leaves
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Leaf:
    """One tunable, as the UI and the CLI see it."""

    key: str
    value: Any
    type: Any
    meta: Meta


def leaves(tree: Any, path: str = "") -> Iterator[Leaf]:
    """Every leaf of a tree, depth first, lists of sections expanded by index."""
    hints = _hints(type(tree))
    for f in dataclasses.fields(tree):
        key = _join(path, f.name)
        value = getattr(tree, f.name)
        tp = hints[f.name]
        if dataclasses.is_dataclass(value):
            yield from leaves(value, key)
        elif typing.get_origin(tp) is tuple and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            for i, v in enumerate(value):  # a list of sections (possibly empty)
                yield from leaves(v, _join(key, i))
        else:
            yield Leaf(key, value, hints[f.name], _meta(f))


def field_meta(root: type, key: str) -> Meta:
    """The metadata of a dotted key of the tree ``root``."""
    cls: Any = root
    meta = Meta("")
    for part in key.split("."):
        if _INDEX.match(part):
            continue
        fs = {f.name: f for f in dataclasses.fields(cls)}
        if part not in fs:
            raise ParamError(key, f"no such key {part!r}")
        meta = _meta(fs[part])
        tp = _hints(cls)[part]
        if typing.get_origin(tp) is tuple:
            tp = typing.get_args(tp)[0]
        cls = tp
    return meta


_MISSING = object()


def changed_keys(old: Any, new: Any) -> list[str]:
    """Dotted keys (down to leaves) whose values differ, or that exist in only one tree."""
    a = {leaf.key: leaf.value for leaf in leaves(old)}
    b = {leaf.key: leaf.value for leaf in leaves(new)}
    return sorted(k for k in a.keys() | b.keys() if a.get(k, _MISSING) != b.get(k, _MISSING))
