"""Presets: JSON files of the parameter tree in ``presets/``.

A preset may leave keys out (they take their defaults); one saved from the dashboard or with
``juggle presets show`` holds the full tree. Saving is atomic (temporary file, then rename)
and refuses to overwrite unless asked to.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from .bounds import MAX_PRESET_BYTES
from .files import PROJECT_ROOT
from .params import ParamError, Params, loads, migrate, parse_json, to_json
from .params.tree import from_dict_all

PRESET_DIR = PROJECT_ROOT / "presets"
DEFAULT_PRESET = "three_ball_cascade"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


class PresetError(ParamError):
    pass


def list_presets(directory: Path = PRESET_DIR) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.json"))


def description(name: str, directory: Path = PRESET_DIR) -> str:
    """The one-line ``description`` of the preset NAME ("" when it has none); a file that
    cannot be read says so instead (listing presets never fails on one bad file)."""
    path = directory / f"{name}.json"
    try:
        if path.stat().st_size > MAX_PRESET_BYTES:
            return f"(not read: larger than {MAX_PRESET_BYTES} bytes)"
        data = parse_json(path.read_text(encoding="utf-8"), source=str(path))
    except (OSError, UnicodeDecodeError, ParamError) as e:
        return f"(not read: {getattr(e, 'message', e)})"
    text = data.get("description", "") if isinstance(data, dict) else ""
    return " ".join(text.split()) if isinstance(text, str) else ""


def parse(text: str | bytes, source: str = "preset", *, every_error: bool = False) -> Params:
    """A validated tree from preset JSON. ``every_error``: a bad tree raises
    :class:`~engine.params.tree.ParamErrors` listing every bad key, not just the first."""
    if not every_error:
        return loads(text, source=source)
    return from_dict_all(Params, migrate(parse_json(text, source)))


def resolve(name_or_path: str, directory: Path = PRESET_DIR) -> Path:
    """A preset name (``one_ball``) or a path to a JSON file."""
    p = Path(name_or_path)
    if p.suffix == ".json" or os.sep in name_or_path or p.is_file():
        if p.is_dir():
            raise PresetError("", f"{name_or_path!r} is a directory, not a preset file")
        if not p.is_file():
            raise PresetError("", f"no preset file {name_or_path!r}")
        return p
    candidate = directory / f"{name_or_path}.json"
    if not candidate.is_file():
        known = ", ".join(list_presets(directory)) or "none"
        raise PresetError("", f"no preset named {name_or_path!r} (known: {known})")
    return candidate


def load(name_or_path: str, directory: Path = PRESET_DIR, *, every_error: bool = False) -> Params:
    """A preset by name or path (``every_error``: report all bad keys, see :func:`parse`)."""
    return _read(resolve(name_or_path, directory), every_error=every_error)


def _read(path: Path, *, every_error: bool = False) -> Params:
    try:
        size = path.stat().st_size
        if size > MAX_PRESET_BYTES:
            raise PresetError(
                "", f"{path} is {size} bytes; a preset may have at most {MAX_PRESET_BYTES}"
            )
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PresetError("", f"cannot read {path}: {e}") from None
    return parse(text, source=str(path), every_error=every_error)


def load_named(name: str, directory: Path = PRESET_DIR) -> Params:
    """The preset ``directory/NAME.json`` by its plain name, never a path (what the dashboard
    may ask for on behalf of a network client; :func:`load` is for the command line)."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise PresetError("", f"{name!r} is not a preset name")
    if name not in list_presets(directory):
        known = ", ".join(list_presets(directory)) or "none"
        raise PresetError("", f"no preset named {name!r} (known: {known})")
    return _read(directory / f"{name}.json")


def check_name(name: str) -> None:
    if not NAME_PATTERN.match(name):
        raise PresetError(
            "",
            f"preset name {name!r} is not allowed: use letters, digits, '_' and '-', "
            "starting with a letter or digit, at most 64 characters",
        )


def save(
    params: Params, name: str, *, overwrite: bool = False, directory: Path = PRESET_DIR
) -> Path:
    """Write ``params`` to ``directory/NAME.json`` atomically."""
    check_name(name)
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"{name}.json"
    if target.exists() and not overwrite:
        raise FileExistsError(f"preset {name!r} exists; confirm to overwrite it")
    return write_atomic(params, target)


def write_atomic(params: Params, target: Path) -> Path:
    """Write ``params`` to the file ``target`` atomically (temporary file, then rename)."""
    directory = target.parent
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(to_json(params))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
