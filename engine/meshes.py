"""Visual meshes for drawing: vertices and triangles of a robot's mesh files.

dartpy 6.20's ``MeshShape`` gives the file it loaded (``getMeshPath``) and its scale, but not
its vertices, so the file is read again here with trimesh (the same file, already checked by
``engine.files``; measured: its bounding box equals DART's for every Panda and Baxter mesh).
A file's parts are merged by material colour, so a mesh file becomes one part per colour;
each is decimated by vertex clustering until the file has at most ``MAX_MESH_FACES``
triangles, so what a dashboard must draw stays bounded whatever a URDF names.

Results are cached (keyed by path, size, modification time, scale and face budget): a world
rebuilt from the same robot, and the test world the runner builds to check a robot, reuse
them. The arrays are read-only and may be shared between threads and snapshots.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bounds import MAX_MESH_FACES

_CACHE_SIZE = 128
_cache: OrderedDict[tuple, tuple[MeshPart, ...]] = OrderedDict()
_lock = threading.Lock()


class MeshLoadError(ValueError):
    """A mesh file cannot be read for drawing (the message says why)."""


@dataclass(frozen=True)
class MeshPart:
    """One colour's worth of a mesh file, scaled, in the mesh's own frame."""

    vertices: np.ndarray
    """(n, 3) float32, read-only [m]"""
    faces: np.ndarray
    """(m, 3) uint32 indices into ``vertices``, read-only"""
    color: tuple[float, float, float] | None
    """the file's material colour (0–1), None where the file gives none"""


def _frozen(a: np.ndarray, dtype: type) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=dtype)
    out.flags.writeable = False
    return out


def _cells(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique rows of non-negative (n, 3) integer ``keys``: (first index of each, inverse).
    Packed into one int64 per row when they fit (a 1-D unique is much faster)."""
    top = int(keys.max()) + 1 if len(keys) else 1
    if top < 1 << 21:
        packed = (keys[:, 0] << 42) | (keys[:, 1] << 21) | keys[:, 2]
        _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    else:
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def merge_vertices(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices that coincide (to a millionth of the mesh's size) merged; faces that
    collapse, and repeated faces, dropped."""
    if len(v) == 0:
        return v, f
    lo = v.min(axis=0)
    tol = max(float((v.max(axis=0) - lo).max()), 1e-9) * 1e-6
    first, inverse = _cells(np.round((v - lo) / tol).astype(np.int64))
    return _reindex(v[first], inverse[f])


def _reindex(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[ok]
    if len(f):
        keep, _ = _cells(np.sort(f, axis=1))
        f = f[np.sort(keep)]
    used, f_new = np.unique(f, return_inverse=True)
    return v[used], f_new.reshape(-1, 3)


def cluster(v: np.ndarray, f: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: every vertex moves to the mean of its grid cell of side ``cell``."""
    lo = v.min(axis=0)
    _, inverse = _cells(np.floor((v - lo) / cell).astype(np.int64))
    counts = np.bincount(inverse)
    means = np.stack([np.bincount(inverse, weights=v[:, k]) / counts for k in range(3)], axis=1)
    return _reindex(means, inverse[f])


def decimate(v: np.ndarray, f: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_faces`` triangles: duplicates merged, then the finest clustering grid
    that fits (a binary search over its resolution)."""
    v, f = merge_vertices(np.asarray(v, float), np.asarray(f, np.int64))
    if len(f) <= max_faces:
        return v, f
    extent = float((v.max(axis=0) - v.min(axis=0)).max())
    lo, hi = 1, 4096
    best = cluster(v, f, extent)  # one cell: nothing left
    while lo <= hi:
        k = (lo + hi) // 2
        v2, f2 = cluster(v, f, extent / k)
        if len(f2) <= max_faces:
            best, lo = (v2, f2), k + 1
        else:
            hi = k - 1
    return best


def _color(geometry) -> tuple[float, float, float] | None:
    visual = getattr(geometry, "visual", None)
    try:
        if visual is None:
            return None
        if getattr(visual, "kind", None) in ("face", "vertex"):
            c = visual.main_color
        elif hasattr(visual, "material"):
            c = visual.material.main_color
        else:
            return None
    except Exception:  # a material trimesh cannot summarise: no colour
        return None
    c = np.asarray(c, float).reshape(-1)
    if c.size < 3:
        return None
    return tuple(round(float(x) / 255.0, 3) for x in c[:3])  # type: ignore[return-value]


def _read(path: Path) -> list[tuple[np.ndarray, np.ndarray, tuple[float, float, float] | None]]:
    import trimesh  # here: importing the engine should not need it

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as e:  # trimesh raises many kinds
        raise MeshLoadError(f"{path.name}: {type(e).__name__}: {e}") from None
    parts = []
    for node in scene.graph.nodes_geometry:
        T, name = scene.graph[node]
        g = scene.geometry.get(name)
        if g is None or not hasattr(g, "faces") or len(g.faces) == 0:
            continue
        v = np.asarray(g.vertices, float) @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
        parts.append((v, np.asarray(g.faces, np.int64), _color(g)))
    if not parts:
        raise MeshLoadError(f"{path.name}: no triangles")
    return parts


def load_parts(
    path: Path, scale: tuple[float, float, float], max_faces: int = MAX_MESH_FACES
) -> tuple[MeshPart, ...]:
    """The parts of mesh file ``path`` (already checked) scaled by ``scale``, one per colour,
    together at most ``max_faces`` triangles."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns, tuple(scale), max_faces)
    with _lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    groups: dict[tuple | None, list[tuple[np.ndarray, np.ndarray]]] = {}
    for v, f, color in _read(path):
        groups.setdefault(color, []).append((v * np.asarray(scale, float), f))
    merged = []
    for color, items in groups.items():
        offsets = np.cumsum([0] + [len(v) for v, _ in items[:-1]])
        v = np.concatenate([v for v, _ in items])
        f = np.concatenate([f + o for (_, f), o in zip(items, offsets, strict=True)])
        merged.append((v, f, color))
    total = sum(len(f) for _, f, _ in merged)
    parts = []
    for v, f, color in merged:
        budget = max(int(max_faces * len(f) / total), 4)
        v2, f2 = decimate(v, f, budget)
        if len(f2) == 0:
            continue
        parts.append(MeshPart(_frozen(v2, np.float32), _frozen(f2, np.uint32), color))
    result = tuple(parts)
    with _lock:
        _cache[key] = result
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return result
