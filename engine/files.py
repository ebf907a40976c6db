"""Where the engine may read robot descriptions and their meshes from.

A preset names its URDF by path, and the dashboard lets a client edit that path, so the
engine reads only files under the project and the directories its operator named on the
command line (``--allow-dir``), each within a size cap (``engine.bounds``). Mesh files that
a URDF names are checked the same way before DART opens them.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

from .bounds import MAX_MESH_BYTES, MAX_URDF_BYTES
from .params import ParamError

PROJECT_ROOT = Path(__file__).resolve().parent.parent


class FileAccessError(ParamError):
    """A file the preset names cannot be read: missing, too big, or outside the allowed
    directories."""


@dataclass(frozen=True)
class FileAccess:
    """The directories robot files may come from (resolved, symlinks followed)."""

    roots: tuple[Path, ...] = field(default_factory=lambda: (PROJECT_ROOT,))

    @classmethod
    def with_dirs(cls, dirs: list[str] | tuple[str, ...] | None) -> FileAccess:
        """The project plus ``dirs`` (each must exist)."""
        roots = [PROJECT_ROOT]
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

    def urdf(self, name: str, *, key: str) -> Path:
        """The URDF file a preset names (relative to the project, or absolute)."""
        path = Path(name).expanduser()
        if not path.is_absolute():
            path = PROJECT_ROOT / path
        return self.check(path, key=key, what="URDF file", max_bytes=MAX_URDF_BYTES)

    def urdf_meshes(self, urdf: Path, *, key: str) -> list[Path]:
        """Check every mesh file ``urdf`` names; returns them (raises on the first bad one)."""
        try:
            root = ET.parse(urdf).getroot()
        except ET.ParseError as e:
            raise FileAccessError(key, f"{str(urdf)!r} is not valid XML: {e}") from None
        meshes = []
        for mesh in root.iter("mesh"):
            uri = mesh.get("filename", "")
            meshes.append(self._mesh(uri, urdf, key=key))
        return meshes

    def _mesh(self, uri: str, urdf: Path, *, key: str) -> Path:
        parsed = urlparse(uri)
        if parsed.scheme == "file":
            path = Path(unquote(parsed.path))
        elif parsed.scheme == "":
            path = Path(uri)
            if not path.is_absolute():
                path = urdf.parent / path
        else:
            raise FileAccessError(
                key, f"mesh {uri!r} in {urdf.name}: {parsed.scheme}:// URIs are not supported"
            )
        return self.check(path, key=key, what=f"mesh in {urdf.name}", max_bytes=MAX_MESH_BYTES)
