"""Slow steps off the 1 kHz tick: a job runs in a worker thread, its result reaches a later tick.

Marker detection (a few ms a frame) and the recogniser's forward pass (about 1 ms, 5 ms
at p99) do not fit in a 1 ms tick. The tick hands such a job to a `Worker` and picks the
result up on a later tick; OpenCV and torch release the GIL while they compute, so the
thread runs beside the control loop.

When a result counts is declared, not measured. `Processing.deterministic` (lock-step):
every job is due at its arrival time plus `Processing.latency`, and the tick that reaches
that time waits for its result if the thread has not finished, so a run is the same bit
for bit whether the job ran in a thread or inline. Otherwise (wall clock) a tick takes
only results that are ready and never waits. `Processing.threaded` False runs each job
inline at submission (the reference that the threaded runs are compared with).
"""
from __future__ import annotations

from array import array
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from time import perf_counter
from typing import Generic, TypeVar

#: slack for float rounding of tick times when a result's due time is compared with `now`, s
_TOLERANCE = 1e-9
J = TypeVar("J")
R = TypeVar("R")


@dataclass(frozen=True)
class Processing:
    """How a slow step's results reach the tick (see the module docstring)."""

    threaded: bool = False
    deterministic: bool = True
    latency: float = 0.0  # s from a job's arrival to when its result counts (deterministic only)

    def __post_init__(self) -> None:
        if not (0.0 <= self.latency <= 10.0):
            raise ValueError(f"a declared processing latency is 0 to 10 s, got {self.latency!r}")


#: inline, results at their arrival time: what the controller did before the workers
INLINE = Processing()
#: a worker thread, results at their arrival time: lock-step runs, the same bits as INLINE
LOCKSTEP = Processing(threaded=True)
#: a worker thread, results when ready: the dry run and the lab
WALL_CLOCK = Processing(threaded=True, deterministic=False)


@dataclass
class _Job(Generic[J]):
    due: float
    job: J
    future: Future


class Worker(Generic[J, R]):
    """Runs `work(job)` in one thread (or inline) and hands back (job, result) in submission order."""

    def __init__(self, work: Callable[[J], R], name: str, processing: Processing) -> None:
        self.work = work
        self.processing = processing
        self._pool = ThreadPoolExecutor(1, thread_name_prefix=name) if processing.threaded else None
        self._jobs: deque[_Job[J]] = deque()
        self.durations = array("d")  # s of each job's work (8 bytes a job), for `ciac-harness bench`

    def _run(self, job: J) -> R:
        t0 = perf_counter()
        try:
            return self.work(job)
        finally:
            self.durations.append(perf_counter() - t0)

    @property
    def pending(self) -> int:
        """Jobs submitted whose results have not been taken."""
        return len(self._jobs)

    def busy(self) -> bool:
        """Whether a job is still computing (or waiting to)."""
        return any(not job.future.done() for job in self._jobs)

    def submit(self, job: J, arrival: float) -> None:
        """Start `job`, which arrived at `arrival` (controller time, s)."""
        if self._pool is not None:
            future = self._pool.submit(self._run, job)
        else:
            future = Future()
            try:
                future.set_result(self._run(job))
            except Exception as error:  # re-raised where the result is taken, as inline code would
                future.set_exception(error)
        self._jobs.append(_Job(arrival + self.processing.latency, job, future))

    def drop_queued(self) -> int:
        """Cancel the jobs not started yet (newest-only hand-over); how many were dropped."""
        kept: deque[_Job[J]] = deque(job for job in self._jobs if not job.future.cancel())
        dropped = len(self._jobs) - len(kept)
        self._jobs = kept
        return dropped

    def take(self, now: float) -> list[tuple[J, R]]:
        """The results that count at `now`: deterministic, every job due by `now` (waiting for
        it); otherwise every finished job, never waiting. A job's exception is raised here."""
        out: list[tuple[J, R]] = []
        jobs, wait = self._jobs, self.processing.deterministic
        while jobs:
            head = jobs[0]
            if wait:
                if head.due > now + _TOLERANCE:
                    break
            elif not head.future.done():
                break
            jobs.popleft()
            out.append((head.job, head.future.result()))
        return out

    def close(self) -> None:
        """Drop what has not started, wait for the running job, join the thread (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._jobs.clear()
