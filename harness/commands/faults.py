"""`ciac-harness faults [--json FILE] [--only NAME ...] [--jobs N | --cluster ADDRESS|local[:N]]`: every
fault scenario and the fault matrix; each fault is one job (`harness.jobs`), so the matrix is the
same in one process, a process pool or on a Dask cluster."""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from harness.cli_defaults import CLUSTER_HELP, FAULT_DIR
from harness.cli_types import existing_folder, non_negative_int, output_file, positive_int

if TYPE_CHECKING:
    from harness.faults.spec import FaultScenario


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("faults", help="inject every fault scenario and print the fault matrix")
    parser.add_argument("--json", type=output_file, default=None, help="also write the matrix to this file")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="run only these fault scenarios")
    parser.add_argument("--dir", type=existing_folder, default=FAULT_DIR, help="folder of fault scenario files")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--jobs", type=positive_int, default=1, help="faults run in parallel processes")
    parser.add_argument("--cluster", help=CLUSTER_HELP)
    parser.set_defaults(func=main)


def fault_job(job: tuple[FaultScenario, int]) -> dict:
    """One fault run as a job: its matrix row's fields."""
    from dataclasses import fields

    from harness.faults.matrix import FaultRow
    from harness.faults.run import run_fault

    fault, seed = job
    row = run_fault(fault, seed=seed)
    return {f.name: getattr(row, f.name) for f in fields(FaultRow)}


def main(args: argparse.Namespace) -> int:
    import json
    import time

    from harness.atomic import write_atomic
    from harness.faults.matrix import FaultRow, matrix_json, print_matrix
    from harness.faults.spec import load_faults
    from harness.jobs import Backend, Job, JobsFailed, run_jobs

    backend = Backend.from_args(args)
    faults = load_faults(args.dir, args.only)  # every file checked whole before the first runs
    start = time.perf_counter()  # reported only
    jobs = [Job(f"fault-{f.name}", (f, args.seed), seed=args.seed,
                rerun=f"ciac-harness faults --only {f.name} --seed {args.seed} --dir {args.dir}") for f in faults]

    def done(job: Job, fields_: dict) -> None:
        row = FaultRow(**fields_)
        print(f"{row.fault}: {'pass' if row.passed else 'FAIL'} ({row.wall_time_s:.1f} s)", flush=True)

    try:
        rows = [FaultRow(**r) for r in run_jobs(fault_job, jobs, backend, on_done=done)]
    except JobsFailed:
        return 1
    wall = time.perf_counter() - start
    print_matrix(rows)
    passed = sum(r.passed for r in rows)
    unsafe = sum(r.unsafe_commands for r in rows)
    print(f"{passed} of {len(rows)} faults detected within their bound; {unsafe} unsafe command(s); {wall:.0f} s wall")
    for row in rows:
        for line in row.violations:
            print(f"  {row.fault}: {line}")
    if args.json:
        write_atomic(args.json, json.dumps(matrix_json(rows, args.seed, wall), indent=2).encode())
    return 0 if passed == len(rows) else 1
