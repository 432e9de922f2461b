"""`run_jobs`: every job's result in job order, from the store where it is there already,
from the chosen back end otherwise, each stored as it finishes."""
from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.markup import escape

from harness.exit_status import BadInput
from harness.jobs.identity import code_version, git_describe
from harness.jobs.pool import pool_outcomes
from harness.jobs.progress import job_progress
from harness.jobs.store import JobStore, round_trip

Outcomes = Iterator[tuple[int, Any, BaseException | None]]


@dataclass(frozen=True)
class Job:
    """One unit of work: `payload` is what the job function takes; `key` names its result."""

    key: str
    payload: Any
    identity: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    rerun: str = ""  # a command that runs this job alone


@dataclass(frozen=True)
class Backend:
    """Where jobs run: `cluster` (a Dask address or local[:N]) if given, else `processes` local processes."""

    processes: int = 1
    cluster: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Backend:
        jobs = getattr(args, "jobs", None)
        backend = cls(1 if jobs is None else jobs, getattr(args, "cluster", None))
        if backend.processes < 1:
            raise BadInput(f"--jobs must be at least 1, got {backend.processes}")
        if backend.cluster is not None:
            from harness.jobs.cluster import parse_cluster

            parse_cluster(backend.cluster)
        return backend

    def describe(self) -> str:
        if self.cluster is not None:
            return f"Dask cluster {self.cluster}"
        return "this process" if self.processes == 1 else f"{self.processes} processes"


@dataclass(frozen=True)
class JobFailure:
    job: Job
    error: str


class JobsFailed(Exception):
    """Some jobs raised; the others' results are kept in the store."""

    def __init__(self, failures: list[JobFailure]) -> None:
        super().__init__(f"{len(failures)} job(s) failed: " + ", ".join(f.job.key for f in failures))
        self.failures = failures


@contextlib.contextmanager
def _outcomes(fn: Callable[[Any], Any], jobs: Sequence[Job],
              backend: Backend) -> Iterator[tuple[Outcomes, Callable[[], int]]]:
    payloads = [j.payload for j in jobs]
    if backend.cluster is None:
        yield pool_outcomes(fn, payloads, backend.processes), lambda: backend.processes
        return
    from harness.jobs.cluster import cluster_outcomes, dask_client, worker_slots

    with dask_client(backend.cluster) as client:
        yield cluster_outcomes(client, fn, payloads, [j.key for j in jobs]), lambda: worker_slots(client)


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Job], backend: Backend = Backend(),
             store: JobStore | None = None, on_done: Callable[[Job, Any], None] | None = None,
             console: Console | None = None) -> list[Any]:
    """`[fn(job.payload) for job in jobs]` as the store gives them back (see `store.round_trip`),
    so a result is the same whether computed now, on any back end, or by an earlier run.

    Jobs already in `store` are not run again; each other job's result is stored the moment
    it arrives. `on_done(job, result)` is called for stored jobs first, then as jobs finish.
    A job that raises does not stop the others: when all are through, each failure is
    printed with its seed and the command that reruns it alone, and `JobsFailed` raised.
    """
    if len({j.key for j in jobs}) != len(jobs):
        raise ValueError("two jobs share a key")
    console = console or Console(stderr=True)
    results: dict[str, Any] = {}
    for job in jobs:
        stored = None if store is None else store.load(job.key)
        if stored is not None:
            results[job.key] = stored
    todo = [j for j in jobs if j.key not in results]
    if store is not None:
        console.print(f"{len(results)} of {len(jobs)} jobs already in {store.folder}/, "
                      f"{len(todo)} to run on {backend.describe()}", soft_wrap=True)
    for job in jobs:
        if job.key in results and on_done is not None:
            on_done(job, results[job.key])
    failures: list[JobFailure] = []
    if todo:
        provenance = {"code": code_version(), "git": git_describe()}
        with job_progress(console) as progress, _outcomes(fn, todo, backend) as (outcomes, slots):
            task = progress.add_task("jobs", total=len(jobs), completed=len(results),
                                     running=min(slots(), len(todo)), failed=0)
            started = time.perf_counter()  # reported only
            for i, result, error in outcomes:
                job = todo[i]
                if error is not None:
                    failures.append(JobFailure(job, f"{type(error).__name__}: {error}"))
                    console.print(f"[red]failed[/red] {job.key} (seed {job.seed}): {escape(failures[-1].error)}",
                                  soft_wrap=True)
                else:
                    result = round_trip(result)
                    if store is not None:
                        store.save(job.key, job.identity, result,
                                   {**provenance, "wall_s_since_start": time.perf_counter() - started})
                    results[job.key] = result
                    if on_done is not None:
                        on_done(job, result)
                left = len(jobs) - len(results) - len(failures)
                progress.update(task, completed=len(results), running=min(slots(), left), failed=len(failures))
    if failures:
        for failure in failures:
            console.print(f"job {failure.job.key} (seed {failure.job.seed}) failed: {failure.error}\n"
                          f"  rerun it alone: {failure.job.rerun}", soft_wrap=True, markup=False)
        if store is not None:
            console.print(f"the {len(results)} finished jobs are kept in {store.folder}/: "
                          "the same command again runs only the failed ones", soft_wrap=True)
        raise JobsFailed(failures)
    return [results[j.key] for j in jobs]
