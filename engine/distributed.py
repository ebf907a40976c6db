"""Runs on Ray: ``juggle eval`` and ``juggle tune`` schedule :func:`engine.evaluate.run_chunks`
here, one Ray task per run, on a local Ray started in this process (``ray.init(num_cpus=N)``)
or on an existing cluster (``--address``, a head started with ``ray start --head``).

A run is a streaming-generator task: it yields the run's summary after every chunk of
simulated time, so the caller sees progress (and a tuning study can prune a trial between
chunks, cancelling its tasks). The preset travels as JSON and each task rebuilds its own
:class:`~engine.simulation.Simulation`, so its numbers are those of ``juggle run`` with the same
seed and condition, whichever worker ran it. Every machine of a cluster needs the project
installed (the same ``pip install -e .``): its workers import ``engine`` from there.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from .evaluate import Condition, aggregate, run_chunks, run_row
from .files import FileAccess
from .params import ParamError

OBJECT_STORE_BYTES = 128 * 1024 * 1024
"""object store of a local Ray (summaries are a few kB)"""
WAIT_S = 0.25
"""longest the scheduler blocks in ray.wait before it looks at its deadlines again [s]"""


@dataclass(frozen=True)
class RunSpec:
    """One run: the preset (JSON), a seed, a condition, a duration."""

    tree: str
    seed: int
    condition: Condition
    duration: float
    chunk_s: float | None = None


def ray_module() -> Any:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
    import ray

    return ray


WORKER_NICENESS = 0
"""niceness of a local Ray's workers started by the command line: as ``juggle run``'s (Ray's
own default is 15, which starves them on a machine shared with other work)"""


def connect(
    *, address: str | None = None, jobs: int | None = None, niceness: int = WORKER_NICENESS
) -> dict:
    """Start a local Ray with ``jobs`` CPUs (default: this machine's) whose workers run at
    ``niceness``, or join the cluster at ``address`` (its workers run as it was started);
    nothing if this process is connected already. Returns what it joined."""
    ray = ray_module()
    if not ray.is_initialized():
        os.environ["RAY_worker_niceness"] = str(niceness)
        if address:
            try:
                ray.init(address=address, log_to_driver=False)
            except ConnectionError as e:
                raise ParamError("--address", f"no Ray cluster at {address}: {e}") from None
        else:
            ray.init(
                num_cpus=jobs or os.cpu_count() or 1,
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=OBJECT_STORE_BYTES,
            )
    ctx = ray.get_runtime_context()
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    return {
        "address": ctx.gcs_address,
        "nodes": [n["NodeID"] for n in nodes],
        "cpus": ray.cluster_resources().get("CPU", 0.0),
    }


def _task(ray: Any) -> Any:
    """The remote generator (defined once ``ray`` is imported)."""
    global _REMOTE
    if _REMOTE is None:

        @ray.remote(num_cpus=1, max_retries=0)
        def run_remote(spec: RunSpec, allow_dirs: tuple[str, ...]) -> Iterator[dict]:
            ctx = ray.get_runtime_context()
            worker = {"node": ctx.get_node_id(), "pid": os.getpid()}
            access = FileAccess.with_dirs(list(allow_dirs)) if allow_dirs else None
            for summary in run_chunks(
                spec.tree,
                spec.seed,
                spec.condition,
                spec.duration,
                chunk_s=spec.chunk_s,
                access=access,
            ):
                summary["worker"] = worker
                yield summary

        _REMOTE = run_remote
    return _REMOTE


_REMOTE: Any = None


@dataclass
class Job:
    """A submitted run and what it has said so far."""

    key: Any
    spec: RunSpec
    gen: Any = None
    summaries: list[dict] = field(default_factory=list)
    done: bool = False
    error: str | None = None

    @property
    def latest(self) -> dict | None:
        return self.summaries[-1] if self.summaries else None


class Scheduler:
    """Submits runs as Ray tasks, at most ``jobs`` at a time, and hands back their summaries
    as they arrive (:meth:`poll`). One thread drives it."""

    def __init__(self, *, jobs: int, allow_dirs: Sequence[str] = ()) -> None:
        self.ray = ray_module()
        self.remote = _task(self.ray)
        self.jobs = max(1, jobs)
        self.allow_dirs = tuple(allow_dirs)
        self.queue: list[Job] = []
        self.running: dict[Any, Job] = {}
        """generator → job"""

    def submit(self, key: Any, spec: RunSpec) -> Job:
        job = Job(key, spec)
        self.queue.append(job)
        self._start()
        return job

    @property
    def busy(self) -> int:
        return len(self.running) + len(self.queue)

    @property
    def free(self) -> int:
        """how many more runs would start at once"""
        return max(0, self.jobs - len(self.running) - len(self.queue))

    def _start(self) -> None:
        while self.queue and len(self.running) < self.jobs:
            job = self.queue.pop(0)
            job.gen = self.remote.remote(job.spec, self.allow_dirs)
            self.running[job.gen] = job

    def cancel(self, jobs: Sequence[Job]) -> None:
        """Stop these runs (queued ones never start)."""
        for job in jobs:
            if job in self.queue:
                self.queue.remove(job)
            if job.gen is not None and job.gen in self.running:
                del self.running[job.gen]
                try:
                    self.ray.cancel(job.gen)  # a KeyboardInterrupt in the task: the worker stays
                except Exception:  # already finished
                    pass
            job.done = True
        self._start()

    def poll(self, timeout: float = WAIT_S) -> list[Job]:
        """Wait up to ``timeout`` for news; return the jobs that have a new summary or ended."""
        if not self.running:
            self._start()
            return []
        ready, _ = self.ray.wait(list(self.running), num_returns=1, timeout=timeout)
        changed = []
        for gen in ready:
            job = self.running[gen]
            try:
                ref = next(gen)
                job.summaries.append(self.ray.get(ref))
            except StopIteration:
                job.done = True
                del self.running[gen]
            except Exception as e:  # the task failed: say why, never hang
                job.done = True
                job.error = f"{type(e).__name__}: {_first_lines(str(e))}"
                del self.running[gen]
            changed.append(job)
        self._start()
        return changed


def _first_lines(text: str, n: int = 12) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return "\n".join(lines[-n:])


class RunError(RuntimeError):
    """A run failed on its worker (the message has the end of its traceback)."""


def evaluate(
    specs: Sequence[RunSpec],
    *,
    jobs: int,
    allow_dirs: Sequence[str] = (),
    progress: Callable[[float, str], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> dict:
    """Run every spec on Ray (connected already, :func:`connect`); the runs' rows in the
    order of ``specs`` and the overall numbers (:func:`engine.evaluate.aggregate`)."""
    t0 = time.perf_counter()
    sched = Scheduler(jobs=jobs, allow_dirs=allow_dirs)
    jobs_ = [sched.submit(i, s) for i, s in enumerate(specs)]
    total_sim = sum(s.duration for s in specs) or 1.0
    while any(not j.done for j in jobs_):
        if stop is not None and stop():
            sched.cancel([j for j in jobs_ if not j.done])
            raise KeyboardInterrupt
        sched.poll()
        failed = [j for j in jobs_ if j.error]
        if failed:
            sched.cancel([j for j in jobs_ if not j.done])
            j = failed[0]
            raise RunError(f"run seed {j.spec.seed} {j.spec.condition.name} failed: {j.error}")
        if progress is not None:
            sim = sum(
                (j.latest or {}).get("sim_time_s", 0.0) if not j.done else j.spec.duration
                for j in jobs_
            )
            finished = sum(j.done for j in jobs_)
            progress(sim / total_sim, f"runs {finished}/{len(jobs_)}")
    wall = time.perf_counter() - t0
    rows = []
    for j in jobs_:
        summary = dict(j.latest or {})
        rows.append(run_row(summary))
    return {"runs": rows, "overall": aggregate(rows, wall_time_s=wall)}


class Bar:
    """A one-line progress bar on stderr (a line per 10 % when stderr is not a terminal)."""

    def __init__(self, label: str, enabled: bool = True) -> None:
        self.label = label
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self._last: tuple[int, str] | None = None

    def __call__(self, fraction: float, text: str = "") -> None:
        if not self.enabled:
            return
        pct = int(max(0.0, min(fraction, 1.0)) * 100)
        step = (pct if self.tty else pct // 10, text if fraction >= 1.0 else "")
        if step == self._last:
            return
        self._last = step
        width = 30
        filled = int(width * pct / 100)
        wall = time.perf_counter() - self.t0
        line = f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {pct:3d}% {text}"
        line += f"  {wall:.0f} s"
        end = "\n" if fraction >= 1.0 or not self.tty else ""
        print(("\r" if self.tty else "") + line, end=end, file=sys.stderr, flush=True)
