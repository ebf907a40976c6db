"""Where the engine may read robot descriptions and their meshes from, and how
``package://`` URIs are resolved.

**Allowed roots.** A preset names its URDF by path, and the dashboard lets a client edit that
path (and ``robot.package_dirs``), so the engine reads only files under

* the project,
* the directories its operator named on the command line (``--allow-dir``),
* the installed ``example-robot-data`` share directory (its descriptions, when the wheel is
  installed: ``site-packages/cmeel.prefix/share/example-robot-data``),

each file within a size cap (``engine.bounds``). Where a file is *looked for* is a separate
question from whether it may be *read*: ``robot.package_dirs``, ``ROS_PACKAGE_PATH`` and
``AMENT_PREFIX_PATH`` only say where to look, they never widen the allowed roots. So a client
that sets ``robot.package_dirs`` to ``/etc`` gets "outside the allowed directories", not a
file from there; an operator who keeps descriptions in a ROS workspace starts the engine with
``--allow-dir`` for it. Every mesh a URDF names is resolved and checked this way before DART
opens the URDF, and DART is given exactly the package directories found here.

**Package resolution.** ``package://NAME/rest`` is ``DIR/rest`` for the first directory DIR
of package NAME found in this order:

1. each entry of ``robot.package_dirs`` (relative to the project, or absolute),
2. each entry of ``ROS_PACKAGE_PATH``,
3. ``PREFIX/share/NAME`` for each ``PREFIX`` of ``AMENT_PREFIX_PATH``,
4. the folders above the URDF, nearest first,
5. ``share/NAME`` under the installed Python packages' ``cmeel.prefix`` (where the
   ``example-robot-data`` wheel puts its descriptions).

In 1, 2 and 4 a directory D gives NAME when D is itself the package (its name is NAME, or
its ``package.xml`` says ``<name>NAME</name>``) or when it holds one (``D/NAME``, or a
sub-folder whose ``package.xml`` names NAME); a ``package.xml`` is only read under an allowed
root, so searching reads no file elsewhere (it sees which folders exist, nothing more). A
preset's ``urdf`` may use the same form
(``package://example-robot-data/robots/panda_description/urdf/panda.urdf``), found by 1–3
and 5: this is how the shipped third-party presets name their files without a
machine-specific path.
"""

from __future__ import annotations

import os
import re
import site
import sysconfig
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from urllib.parse import unquote, urlparse

from .bounds import MAX_MESH_BYTES, MAX_URDF_BYTES
from .params import ParamError

PROJECT_ROOT = Path(__file__).resolve().parent.parent
PACKAGE_SCHEME = "package://"
_PACKAGE_XML_NAME = re.compile(rb"<name>\s*([^<\s]+)\s*</name>")


class FileAccessError(ParamError):
    """A file the preset names cannot be read: missing, too big, or outside the allowed
    directories."""


# ----------------------------------------------------------------------------------------------
# Installed descriptions
# ----------------------------------------------------------------------------------------------


def _site_dirs() -> list[Path]:
    dirs = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    try:
        dirs += site.getsitepackages()
    except AttributeError:  # some virtualenvs
        pass
    out: list[Path] = []
    for d in dirs:
        p = Path(d)
        if p not in out:
            out.append(p)
    return out


def installed_share_dirs() -> list[Path]:
    """``cmeel.prefix/share`` of every site-packages directory that has one."""
    return [d / "cmeel.prefix" / "share" for d in _site_dirs() if (d / "cmeel.prefix").is_dir()]


@lru_cache(maxsize=1)
def example_robot_data_dir() -> Path | None:
    """The installed ``example-robot-data`` share directory (resolved), if the wheel is
    installed."""
    for share in installed_share_dirs():
        d = share / "example-robot-data"
        if (d / "robots").is_dir():
            return d.resolve()
    return None


def default_roots() -> tuple[Path, ...]:
    """The project, plus the installed example-robot-data descriptions."""
    erd = example_robot_data_dir()
    return (PROJECT_ROOT,) if erd is None else (PROJECT_ROOT, erd)


# ----------------------------------------------------------------------------------------------
# package:// resolution
# ----------------------------------------------------------------------------------------------


Readable = Callable[[Path], bool]
"""whether a (resolved) path lies under an allowed root"""


def _package_xml_name(d: Path, readable: Readable) -> str | None:
    """The ``<name>`` of ``d/package.xml``, read only where files may be read."""
    if not readable((d / "package.xml").resolve()):
        return None
    try:
        with (d / "package.xml").open("rb") as f:
            head = f.read(65536)
    except OSError:
        return None
    m = _PACKAGE_XML_NAME.search(head)
    return m.group(1).decode("utf-8", "replace") if m else None


def _is_package(d: Path, name: str, readable: Readable) -> bool:
    return d.is_dir() and (d.name == name or _package_xml_name(d, readable) == name)


def _package_in(d: Path, name: str, readable: Readable, *, scan: bool = True) -> Path | None:
    """``d`` if it is package ``name``, else a package ``name`` directly inside it (by folder
    name, or with ``scan`` by the ``package.xml`` of its sub-folders)."""
    if _is_package(d, name, readable):
        return d
    if (d / name).is_dir():
        return d / name
    if not scan:
        return None
    try:
        subdirs = sorted(p for p in d.iterdir() if p.is_dir())
    except OSError:
        return None
    for sub in subdirs[:256]:
        if _package_xml_name(sub, readable) == name:
            return sub
    return None


def _env_dirs(var: str) -> list[Path]:
    return [Path(x).expanduser() for x in os.environ.get(var, "").split(os.pathsep) if x]


def _places(package_dirs: Sequence[str], near: Path | None) -> Iterator[tuple[str, Path, bool]]:
    """(where it came from, directory, whether it is a share prefix) in the search order."""
    for d in package_dirs:
        p = Path(d).expanduser()
        yield "robot.package_dirs", p if p.is_absolute() else PROJECT_ROOT / p, False
    for p in _env_dirs("ROS_PACKAGE_PATH"):
        yield "ROS_PACKAGE_PATH", p, False
    for p in _env_dirs("AMENT_PREFIX_PATH"):
        yield "AMENT_PREFIX_PATH", p / "share", True
    if near is not None:
        for p in [near, *near.parents]:
            yield "above the URDF", p, False
    for p in installed_share_dirs():
        yield "installed", p, True


def find_package(
    name: str,
    *,
    package_dirs: Sequence[str] = (),
    near: Path | None = None,
    readable: Readable = lambda p: True,
) -> tuple[Path | None, list[str]]:
    """The directory of package ``name`` (see the module docstring) and the places
    searched (for an error message). Folders are matched by name anywhere, but a
    ``package.xml`` is read only where ``readable`` allows: the search reads no file outside
    the allowed roots (it only sees which folders exist)."""
    searched: list[str] = []
    for origin, d, share in _places(package_dirs, near):
        if share:
            found = d / name if (d / name).is_dir() else None
            searched.append(f"{d}/{name} ({origin})")
        else:
            upward = origin == "above the URDF"
            found = _package_in(d, name, readable, scan=not upward) if d.is_dir() else None
            if not upward:
                searched.append(f"{d} ({origin})")
        if found is not None:
            return found, searched
    if near is not None:
        searched.append(f"the folders above {near}")
    return None, searched


def split_package_uri(uri: str) -> tuple[str, str]:
    """``package://NAME/rest`` → (NAME, rest)."""
    rest = uri[len(PACKAGE_SCHEME) :]
    name, _, tail = rest.partition("/")
    return name, tail


# ----------------------------------------------------------------------------------------------
# Access
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotFiles:
    """A checked URDF, the mesh files it names, and the package directories they need."""

    urdf: Path
    meshes: tuple[Path, ...]
    packages: dict[str, Path]
    """package name → directory, for ``DartLoader.addPackageDirectory``"""


@dataclass(frozen=True)
class FileAccess:
    """The directories robot files may come from (resolved, symlinks followed)."""

    roots: tuple[Path, ...] = field(default_factory=default_roots)

    @classmethod
    def with_dirs(cls, dirs: list[str] | tuple[str, ...] | None) -> FileAccess:
        """The default roots plus ``dirs`` (each must exist)."""
        roots = list(default_roots())
        for d in dirs or ():
            p = Path(d).expanduser().resolve()
            if not p.is_dir():
                raise FileAccessError("--allow-dir", f"{d!r} is not a directory")
            roots.append(p)
        return cls(tuple(roots))

    def _allowed(self, path: Path) -> bool:
        return any(path == r or r in path.parents for r in self.roots)

    def check(self, path: Path, *, key: str, what: str, max_bytes: int) -> Path:
        """``path`` resolved, if it is a readable file under a root and within ``max_bytes``."""
        real = path.resolve()
        if not self._allowed(real):
            where = ", ".join(str(r) for r in self.roots)
            raise FileAccessError(
                key,
                f"{what} {str(path)!r} is outside the allowed directories ({where}); "
                "start with --allow-dir DIR to allow another",
            )
        if real.is_dir():
            raise FileAccessError(key, f"{what} {str(path)!r} is a directory, not a file")
        if not real.is_file():
            raise FileAccessError(key, f"{what} {str(path)!r} does not exist")
        size = real.stat().st_size
        if size > max_bytes:
            raise FileAccessError(
                key, f"{what} {str(path)!r} is {size} bytes; at most {max_bytes} are read"
            )
        if not os.access(real, os.R_OK):
            raise FileAccessError(key, f"{what} {str(path)!r} cannot be read")
        return real

    def _package_path(
        self, uri: str, *, key: str, what: str, package_dirs: Sequence[str], near: Path | None
    ) -> tuple[str, Path, Path]:
        name, rest = split_package_uri(uri)
        if not name:
            raise FileAccessError(key, f"{what} {uri!r} names no package")
        d, searched = find_package(
            name, package_dirs=package_dirs, near=near, readable=self._allowed
        )
        if d is None:
            raise FileAccessError(
                key,
                f"{what} {uri!r}: package {name!r} not found; searched "
                + "; ".join(searched)
                + " (add its directory to robot.package_dirs)",
            )
        return name, d, d / rest

    def urdf(self, name: str, *, key: str, package_dirs: Sequence[str] = ()) -> Path:
        """The URDF file a preset names (relative to the project, absolute, or
        ``package://NAME/...``)."""
        if name.startswith(PACKAGE_SCHEME):
            _, d, path = self._package_path(
                name, key=key, what="URDF", package_dirs=package_dirs, near=None
            )
            what = f"URDF file (package at {d})"
        else:
            path = Path(name).expanduser()
            if not path.is_absolute():
                path = PROJECT_ROOT / path
            what = "URDF file"
        return self.check(path, key=key, what=what, max_bytes=MAX_URDF_BYTES)

    def robot_files(self, name: str, *, key: str, package_dirs: Sequence[str] = ()) -> RobotFiles:
        """The URDF a preset names with every mesh it names, all checked; raises on the
        first bad one (naming it, and for a package URI the package and where it was)."""
        urdf = self.urdf(name, key=key, package_dirs=package_dirs)
        try:
            root = ET.parse(urdf).getroot()
        except ET.ParseError as e:
            raise FileAccessError(key, f"{str(urdf)!r} is not valid XML: {e}") from None
        meshes: list[Path] = []
        packages: dict[str, Path] = {}
        for mesh in root.iter("mesh"):
            uri = mesh.get("filename", "")
            meshes.append(self._mesh(uri, urdf, key=key, package_dirs=package_dirs, out=packages))
        return RobotFiles(urdf, tuple(dict.fromkeys(meshes)), packages)

    def _mesh(
        self,
        uri: str,
        urdf: Path,
        *,
        key: str,
        package_dirs: Sequence[str],
        out: dict[str, Path],
    ) -> Path:
        what = f"mesh in {urdf.name}"
        parsed = urlparse(uri)
        if uri.startswith(PACKAGE_SCHEME):
            name, d, path = self._package_path(
                uri, key=key, what=what, package_dirs=package_dirs, near=urdf.parent
            )
            if out.get(name, d) != d:
                raise FileAccessError(key, f"{what} {uri!r}: package {name!r} found twice")
            out[name] = d
            what = f"mesh {uri!r} in {urdf.name} (package {name!r} at {d})"
        elif parsed.scheme == "file":
            path = Path(unquote(parsed.path))
        elif parsed.scheme == "":
            path = Path(uri)
            if not path.is_absolute():
                path = urdf.parent / path
        else:
            raise FileAccessError(key, f"{what} {uri!r}: {parsed.scheme}:// URIs are not supported")
        return self.check(path, key=key, what=what, max_bytes=MAX_MESH_BYTES)
