"""The local back end: jobs in this process (one at a time) or in a process pool.

Each lock-step run owns its pybullet worlds, sockets and buses, so runs share nothing
and a process pool is the whole of the parallelism; one process means in-process (easier
to debug, and what most tests use). Workers are started with "spawn", not forked: a fork of
a process whose torch (or OpenMP) thread pool is running can deadlock in the child, as a
training fork did; a spawned worker imports what it needs afresh.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any


_pool_worker = False


def _mark_pool_worker() -> None:
    global _pool_worker
    _pool_worker = True


def in_pool_worker() -> bool:
    """Whether this process is a worker of `pool_outcomes`' pool, whose runs together fill the
    cores (its workers are not daemonic, so `multiprocessing` cannot tell)."""
    return _pool_worker


def pool_outcomes(fn: Callable[[Any], Any], payloads: Sequence[Any],
                  processes: int) -> Iterator[tuple[int, Any, BaseException | None]]:
    """(index, result, None) or (index, None, error) for every payload, as each finishes."""
    if processes == 1 or len(payloads) <= 1:
        for i, payload in enumerate(payloads):
            try:
                result = fn(payload)
            except Exception as error:  # reported with its job by the runner, the others go on
                yield i, None, error
            else:
                yield i, result, None
        return
    with ProcessPoolExecutor(max_workers=min(processes, len(payloads)),
                             mp_context=multiprocessing.get_context("spawn"), initializer=_mark_pool_worker) as pool:
        futures = {pool.submit(fn, payload): i for i, payload in enumerate(payloads)}
        for future in as_completed(futures):
            error = future.exception()
            yield futures[future], None if error is not None else future.result(), error
