"""Run independent simulations in parallel processes, results in job order.

Each lock-step run owns its pybullet worlds, sockets and buses, so runs share nothing
and a process pool is the whole of the parallelism; one job means in-process (easier
to debug, and what the tests use).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

J = TypeVar("J")
R = TypeVar("R")


def run_jobs(fn: Callable[[J], R], jobs: Sequence[J], processes: int = 1,
             on_done: Callable[[J, R], None] | None = None) -> list[R]:
    """`[fn(job) for job in jobs]`, spread over `processes` worker processes; `on_done` as each
    result is collected (in job order), e.g. to print progress."""
    if processes < 1:
        raise ValueError(f"--jobs must be at least 1, got {processes}")
    results: list[R] = []
    if processes == 1 or len(jobs) <= 1:
        for job in jobs:
            results.append(fn(job))
            if on_done is not None:
                on_done(job, results[-1])
        return results
    with ProcessPoolExecutor(max_workers=min(processes, len(jobs))) as pool:
        for job, result in zip(jobs, pool.map(fn, jobs)):
            results.append(result)
            if on_done is not None:
                on_done(job, result)
    return results
