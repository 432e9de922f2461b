"""Run independent simulations in parallel processes, results in job order.

Each lock-step run owns its pybullet worlds, sockets and buses, so runs share nothing
and a process pool is the whole of the parallelism; one job means in-process (easier
to debug, and what the tests use).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TypeVar

J = TypeVar("J")
R = TypeVar("R")


def run_jobs(fn: Callable[[J], R], jobs: Sequence[J], processes: int = 1,
             on_done: Callable[[J, R], None] | None = None) -> list[R]:
    """`[fn(job) for job in jobs]`, spread over `processes` worker processes; `on_done` as each
    job finishes (in the order they finish, so one long run holds back no other's progress)."""
    if processes < 1:
        raise ValueError(f"--jobs must be at least 1, got {processes}")
    if processes == 1 or len(jobs) <= 1:
        results: list[R] = []
        for job in jobs:
            results.append(fn(job))
            if on_done is not None:
                on_done(job, results[-1])
        return results
    with ProcessPoolExecutor(max_workers=min(processes, len(jobs))) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        done: dict[int, R] = {}
        for future in as_completed(futures):
            i = futures[future]
            done[i] = future.result()
            if on_done is not None:
                on_done(jobs[i], done[i])
    return [done[i] for i in range(len(jobs))]
