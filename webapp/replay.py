"""A replay of what just happened: the last :data:`SECONDS` of snapshots, compactly.

:class:`ReplayBuffer` keeps one frame per :data:`FRAME_HZ` of simulated time (the draw
rate), each as a few small float32 arrays — the bodies' poses, the balls, the predicted
paths, both rackets' plans and the counters — so 60 s of a two-arm, five-ball world is a
few MB, however long the engine runs. A frame turns back into a :class:`Snapshot` that the
3D view draws exactly like a live one, parabolas and plans as they were.

The buffer is written to (and read from) a ``.npz`` file: plain arrays (no pickles), with
the parameter tree as JSON, so ``juggle replay FILE`` can rebuild the robot and show the
file (:func:`serve_file`). A buffer holds one world: it starts again when the world is
rebuilt or the simulation is reset.
"""

from __future__ import annotations

import io
import json
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engine.params import Params, loads, to_json
from engine.snapshot import ArmView, PathView, PlanView, Snapshot, VisualShape, frozen_array

SECONDS = 60.0
"""how much of the past the buffer keeps [s of simulated time]"""
FRAME_HZ = 45.0
"""frames kept per simulated second (about what the dashboard draws)"""
FORMAT = "juggle-replay-1"
MAX_FILE_BYTES = 256 << 20
"""the largest replay file :func:`read_npz` opens"""
_PATH = 8
"""a path's floats: track, p (3), v (3), duration"""
_COUNTERS = ("hits", "hits_left", "hits_right", "drops", "consecutive", "max_consecutive")


class ReplayError(ValueError):
    """A replay file that cannot be shown (the message says why)."""


@dataclass(frozen=True)
class Frame:
    """One moment, compactly (float32 arrays)."""

    t: float
    poses: np.ndarray
    """(bodies, 3, 4) world transforms without their last row"""
    balls: np.ndarray
    """(balls, 3) positions"""
    active: np.ndarray
    """(balls,) in play"""
    paths: np.ndarray
    """(k, 8): track, p, v, duration of each predicted path"""
    plans: np.ndarray
    """(2, 13): has a plan, track, t_hit, ball_hit, v_out, normal, flight time"""
    refs: np.ndarray
    """(2, 3) each racket's reference position"""
    counters: np.ndarray
    """(6,) int32: hits, hits per arm, drops, consecutive, best run"""


def _pack_plan(plan: PlanView | None) -> np.ndarray:
    out = np.zeros(13, np.float32)
    if plan is not None:
        out[0] = 1.0
        out[1] = plan.track
        out[2] = plan.t_hit
        out[3:6] = plan.ball_hit
        out[6:9] = plan.v_out
        out[9:12] = plan.normal
        out[12] = plan.flight_time
    return out


def _unpack_plan(row: np.ndarray) -> PlanView | None:
    if row[0] < 0.5:
        return None
    return PlanView(
        int(row[1]),
        float(row[2]),
        frozen_array(row[3:6]),
        frozen_array(row[6:9]),
        frozen_array(row[9:12]),
        float(row[12]),
    )


def pack(snap: Snapshot) -> Frame:
    """A snapshot as a frame."""
    T = np.asarray(snap.body_transforms, dtype=np.float32)[:, :3, :]
    paths = np.array(
        [[p.track, *p.p, *p.v, p.duration] for p in snap.paths], dtype=np.float32
    ).reshape(-1, _PATH)
    return Frame(
        t=float(snap.t),
        poses=T,
        balls=np.asarray(snap.ball_positions, dtype=np.float32),
        active=np.asarray(snap.ball_active, dtype=bool),
        paths=paths,
        plans=np.stack([_pack_plan(a.plan) for a in snap.arms]),
        refs=np.array([a.reference for a in snap.arms], dtype=np.float32),
        counters=np.array(
            [
                snap.hits,
                snap.hits_per_arm[0],
                snap.hits_per_arm[1],
                snap.drops,
                snap.consecutive,
                snap.max_consecutive,
            ],
            dtype=np.int32,
        ),
    )


def unpack(frame: Frame, shapes: tuple[VisualShape, ...], world_version: int) -> Snapshot:
    """A frame as a snapshot the 3D view draws (what it does not keep is empty)."""
    n = frame.poses.shape[0]
    T = np.zeros((n, 4, 4))
    T[:, :3, :] = frame.poses
    T[:, 3, 3] = 1.0
    T.flags.writeable = False
    arms = tuple(
        ArmView(
            plan=_unpack_plan(frame.plans[a]),
            reference=frozen_array(frame.refs[a]),
            manipulability=0.0,
            nu1=0.0,
            nu2=0.0,
            qp_us=0.0,
            position_error=0.0,
            limit_ratios={},
        )
        for a in range(frame.plans.shape[0])
    )
    paths = tuple(
        PathView(int(r[0]), frozen_array(r[1:4]), frozen_array(r[4:7]), float(r[7]))
        for r in frame.paths
    )
    c = [int(x) for x in frame.counters]
    return Snapshot(
        t=frame.t,
        body_transforms=T,
        ball_positions=frozen_array(frame.balls),
        ball_active=np.array(frame.active, dtype=bool),
        paths=paths,
        arms=arms,
        hits=c[0],
        hits_per_arm=(c[1], c[2]),
        drops=c[3],
        consecutive=c[4],
        max_consecutive=c[5],
        qp_failures=0,
        limit_overs={},
        limit_fallbacks=0,
        ticks=0,
        last_impact_error_mm=None,
        warning="",
        pattern_flight_time=0.0,
        world_version=world_version,
        shapes=shapes,
    )


class ReplayBuffer:
    """The last :data:`SECONDS` of one world, a frame per 1/:data:`FRAME_HZ` s (thread-safe:
    the update loop records, GUI callbacks read)."""

    def __init__(self, *, seconds: float = SECONDS, hz: float = FRAME_HZ) -> None:
        self.period = 1.0 / hz
        self.capacity = round(seconds * hz) + 1
        self.frames: deque[Frame] = deque(maxlen=self.capacity)
        self.world_version: int | None = None
        self.params: Params | None = None
        """the tuning of the newest frame (what a file stores)"""
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self.frames)

    def clear(self) -> None:
        with self._lock:
            self.frames.clear()

    def record(self, snap: Snapshot, params: Params) -> bool:
        """Keep ``snap`` if a frame is due (its world's; a reset starts again)."""
        with self._lock:
            if snap.world_version != self.world_version:
                self.frames.clear()
                self.world_version = snap.world_version
            if self.frames:
                last = self.frames[-1].t
                if snap.t < last:  # a reset
                    self.frames.clear()
                elif snap.t - last < self.period * 0.95:
                    return False
            self.frames.append(pack(snap))
            self.params = params
            return True

    def span(self) -> tuple[float, float] | None:
        with self._lock:
            if not self.frames:
                return None
            return self.frames[0].t, self.frames[-1].t

    def at(self, t: float) -> Frame | None:
        """The frame nearest ``t`` (None when empty)."""
        with self._lock:
            if not self.frames:
                return None
            times = np.fromiter((f.t for f in self.frames), float, len(self.frames))
            i = int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))
            if i > 0 and abs(times[i - 1] - t) <= abs(times[i] - t):
                i -= 1
            return self.frames[i]

    def last_drop(self) -> float | None:
        """Time of the most recent drop in the buffer (the first frame that counts it)."""
        with self._lock:
            frames = list(self.frames)
        for k in range(len(frames) - 1, 0, -1):
            if frames[k].counters[3] > frames[k - 1].counters[3]:
                return frames[k].t
        return None

    def nbytes(self) -> int:
        with self._lock:
            return sum(
                sum(a.nbytes for a in (f.poses, f.balls, f.active, f.paths, f.plans, f.refs))
                for f in self.frames
            )

    # -- files ---------------------------------------------------------------------------------

    def to_npz(self) -> bytes:
        """The buffer as a ``.npz`` file (plain arrays and the tuning as JSON text)."""
        with self._lock:
            frames = list(self.frames)
            params, version = self.params, self.world_version
        if not frames:
            raise ReplayError("the replay buffer is empty")
        counts = np.array([len(f.paths) for f in frames], dtype=np.int64)
        meta = {
            "format": FORMAT,
            "frames": len(frames),
            "hz": 1.0 / self.period,
            "world_version": version,
            "saved_unix_s": time.time(),
        }
        out = io.BytesIO()
        np.savez_compressed(
            out,
            meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
            params=np.frombuffer(to_json(params).encode() if params else b"", dtype=np.uint8),
            t=np.array([f.t for f in frames]),
            poses=np.stack([f.poses for f in frames]),
            balls=np.stack([f.balls for f in frames]),
            active=np.stack([f.active for f in frames]),
            plans=np.stack([f.plans for f in frames]),
            refs=np.stack([f.refs for f in frames]),
            counters=np.stack([f.counters for f in frames]),
            path_offsets=np.concatenate([[0], np.cumsum(counts)]),
            paths=np.concatenate([f.paths for f in frames]).reshape(-1, _PATH),
        )
        return out.getvalue()

    def load(self, frames: list[Frame], params: Params, world_version: int) -> None:
        """Replace the buffer by frames read from a file (for this world)."""
        with self._lock:
            self.frames = deque(frames, maxlen=max(self.capacity, len(frames)))
            self.params = params
            self.world_version = world_version


def read_npz(data: bytes | Path) -> tuple[Params, list[Frame]]:
    """The tuning and frames of a replay file; :class:`ReplayError` if it is not one."""
    if isinstance(data, Path):
        try:
            size = data.stat().st_size
        except OSError as e:
            raise ReplayError(f"cannot read {data}: {e.strerror or e}") from None
        if size > MAX_FILE_BYTES:
            raise ReplayError(f"{data} is {size} bytes; a replay file has at most {MAX_FILE_BYTES}")
        data = data.read_bytes()
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
        meta = json.loads(bytes(z["meta"]).decode())
        if meta.get("format") != FORMAT:
            raise ReplayError(f"not a replay file ({meta.get('format')!r}, expected {FORMAT})")
        params = loads(bytes(z["params"]).decode(), source="the replay's tuning")
        t, poses, balls = z["t"], z["poses"], z["balls"]
        active, plans, refs = z["active"], z["plans"], z["refs"]
        counters, offsets, paths = z["counters"], z["path_offsets"], z["paths"]
    except ReplayError:
        raise
    except Exception as e:  # a zip that is not ours, a missing array, bad JSON ...
        raise ReplayError(f"not a replay file: {type(e).__name__}: {e}") from None
    n = len(t)
    shapes_ok = (
        poses.ndim == 4
        and poses.shape[0] == n
        and poses.shape[2:] == (3, 4)
        and balls.shape[:1] == (n,)
        and active.shape[:1] == (n,)
        and plans.shape[:1] == (n,)
        and plans.shape[2:] == (13,)
        and refs.shape[:1] == (n,)
        and counters.shape == (n, len(_COUNTERS))
        and offsets.shape == (n + 1,)
        and paths.ndim == 2
        and paths.shape[1] == _PATH
        and int(offsets[-1]) == len(paths)
        and bool(np.all(np.diff(offsets) >= 0))
        and n > 0
    )
    if not shapes_ok:
        raise ReplayError("a replay file whose arrays do not fit together")
    frames = [
        Frame(
            float(t[k]),
            poses[k].astype(np.float32),
            balls[k].astype(np.float32),
            active[k].astype(bool),
            paths[int(offsets[k]) : int(offsets[k + 1])].astype(np.float32),
            plans[k].astype(np.float32),
            refs[k].astype(np.float32),
            counters[k].astype(np.int32),
        )
        for k in range(n)
    ]
    return params, frames


def serve_file(path: Path, *, host: str = "127.0.0.1", port: int = 8080, access: Any = None) -> int:
    """``juggle replay FILE``: the dashboard, paused, showing the file's frames (exit code)."""
    import sys

    try:
        params, frames = read_npz(Path(path))
    except ReplayError as e:
        print(f"juggle replay: {e}", file=sys.stderr)
        return 2
    from .app import serve

    return serve(params, host=host, port=port, access=access, replay=(Path(path).name, frames))
