"""Slow steps off the 1 kHz tick: a job runs in a worker thread, its result reaches a later tick.

Marker detection (a few ms a frame) and the recogniser's forward pass (about 1 ms, 5 ms
at p99) do not fit in a 1 ms tick. The tick hands such a job to a `Worker` and picks the
result up on a later tick; OpenCV and torch release the GIL while they compute, so the
thread runs beside the control loop.

When a result counts is declared, not measured. `Processing.deterministic` (lock-step):
every job is due at its arrival time plus `Processing.latency`, and the tick that reaches
that time waits for its result if the thread has not finished, so a run is the same bit
for bit whether the job ran in a thread or inline. Otherwise (wall clock) a tick takes
only results that are ready and never waits, and a job submitted during a tick starts
only at `dispatch()`, which the controller calls as the tick's last step: the thread's
own Python (before OpenCV or torch let go of the GIL) then runs while the tick sleeps,
not in the middle of the tick whenever the tick lets go of the GIL. `Processing.threaded`
False runs each job inline at submission (the reference that the threaded runs are
compared with).
"""
from __future__ import annotations

import threading
from array import array
from collections import deque
from collections.abc import Callable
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


class _Job(Generic[J, R]):
    """One job: due time, input, outcome; `done` is held until the job has run."""

    __slots__ = ("due", "job", "result", "error", "done")

    def __init__(self, due: float, job: J) -> None:
        self.due, self.job = due, job
        self.result: R | None = None
        self.error: BaseException | None = None
        self.done = threading.Lock()
        self.done.acquire()


class Worker(Generic[J, R]):
    """Runs `work(job)` in one thread (or inline) and hands back (job, result) in submission order.

    The hand-over is a deque and two locks used as signals (`wake`: the thread sleeps on it
    until the tick has queued work; each job's `done`: held until the job has run), a few
    C calls a job where `concurrent.futures` cost about 25 us of the tick's Python.
    """

    def __init__(self, work: Callable[[J], R], name: str, processing: Processing) -> None:
        self.work = work
        self.processing = processing
        self._jobs: deque[_Job[J, R]] = deque()  # submitted, result not taken (the tick's side)
        self._queue: deque[_Job[J, R]] = deque()  # not started (the thread takes from the left)
        self._closing = False
        self.durations = array("d")  # s of each job's work (8 bytes a job), for `ciac-harness bench`
        self._thread: threading.Thread | None = None
        if processing.threaded:
            self._wake = threading.Lock()
            self._wake.acquire()
            self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
            self._thread.start()

    def _run(self, job: _Job[J, R]) -> None:
        t0 = perf_counter()
        try:
            job.result = self.work(job.job)
        except Exception as error:  # re-raised where the result is taken, as inline code would
            job.error = error
        finally:
            self.durations.append(perf_counter() - t0)
            job.done.release()

    def _serve(self) -> None:
        queue = self._queue
        while True:
            self._wake.acquire()
            while queue:
                try:
                    job = queue.popleft()
                except IndexError:  # the tick dropped it meanwhile
                    break
                self._run(job)
            if self._closing:
                return

    @property
    def pending(self) -> int:
        """Jobs submitted whose results have not been taken."""
        return len(self._jobs)

    def busy(self) -> bool:
        """Whether a job is still computing (or waiting to)."""
        return any(job.done.locked() for job in self._jobs)

    def submit(self, job: J, arrival: float) -> None:
        """Start `job`, which arrived at `arrival` (controller time, s)."""
        entry: _Job[J, R] = _Job(arrival + self.processing.latency, job)
        self._jobs.append(entry)
        if self._thread is None:
            self._run(entry)
            return
        self._queue.append(entry)
        if self.processing.deterministic:
            self.dispatch()

    def dispatch(self) -> None:
        """Let the thread start what is queued (wall clock: the tick's last step)."""
        if self._queue and self._wake.locked():  # only the tick releases it, only the thread takes it
            self._wake.release()

    def drop_queued(self) -> int:
        """Drop the jobs not started yet (newest-only hand-over); how many were dropped."""
        dropped = 0
        while True:
            try:
                entry = self._queue.pop()
            except IndexError:
                break
            self._jobs.remove(entry)
            dropped += 1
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
                head.done.acquire()
            elif not head.done.acquire(blocking=False):
                break
            jobs.popleft()
            if head.error is not None:
                raise head.error
            out.append((head.job, head.result))
        return out

    def close(self) -> None:
        """Drop what has not started, wait for the running job, join the thread (idempotent)."""
        self._queue.clear()
        self._jobs.clear()
        if self._thread is not None and not self._closing:
            self._closing = True
            if self._wake.locked():
                self._wake.release()
            self._thread.join()
