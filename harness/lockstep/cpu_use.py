"""CPU time of a lock-step run, by thread and by process: what the machine's cores bound.

A run's wall time says how fast it went; its CPU time says how much work that was, and
where. On two cores a run that needs 1.0 s of CPU per simulated second cannot go faster
than 2x however its parts are spread over threads and processes, and the per-thread split
shows which part to make cheaper. `RunCpu` reads every Python thread's CPU clock
(`time.pthread_getcpuclockid`: the tick loop, the controller's worker threads) when the
loop starts and when it ends; the process's own clock less theirs is what runs on threads
Python does not know of (the world's step thread in C, library pools). The camera process
reports its own CPU time when it closes (`harness.lockstep.camera_process`).
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

#: the row of the CPU the process's Python threads do not account for
OTHER_THREADS = "other threads (world step, libraries)"
CAMERA_PROCESS = "camera process"


def _python_threads() -> dict[int, tuple[str, float]]:
    """CPU s so far of every live Python thread, by ident (with its name); none where the
    platform has no per-thread CPU clocks."""
    clocks = {}
    for thread in threading.enumerate():
        try:
            clock = time.pthread_getcpuclockid(thread.ident)
            clocks[thread.ident] = (thread.name, time.clock_gettime(clock))
        except (AttributeError, OSError):  # no such clock here, or the thread just ended
            continue
    return clocks


def usable_cores() -> int:
    """Cores this process may run on (its affinity where the platform tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@dataclass
class RunCpu:
    """CPU s of a run per part: `start` when the loop starts, `stop` before anything closes."""

    seconds: dict[str, float] = field(default_factory=dict)
    _threads: dict[int, tuple[str, float]] = field(default_factory=dict, repr=False)
    _process: float = 0.0
    _loop: int | None = None  # the ident of the thread that runs the tick loop

    def start(self) -> None:
        """Called by the thread that runs the tick loop, as the loop starts."""
        self._loop, self._threads, self._process = threading.get_ident(), _python_threads(), time.process_time()

    def stop(self) -> None:
        """Called as the loop ends, while the controller's worker threads still live."""
        process = time.process_time() - self._process
        accounted = 0.0
        for ident, (name, now) in _python_threads().items():
            if ident not in self._threads:
                continue  # started during the run: its time stays with the other threads
            used = now - self._threads[ident][1]
            label = "tick loop" if ident == self._loop else f"{name} thread"
            self.seconds[label] = self.seconds.get(label, 0.0) + used
            accounted += used
        self.seconds[OTHER_THREADS] = max(process - accounted, 0.0)

    def add_process(self, label: str, seconds: float) -> None:
        """CPU s a process beside this one reported for the run."""
        self.seconds[label] = seconds

    @property
    def total_s(self) -> float:
        """CPU s of every row: the threads and the processes beside."""
        return sum(self.seconds.values())
