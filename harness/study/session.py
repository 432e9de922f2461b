"""The bodies of `ciac-harness study reaching|suture`: the paper's two user studies with simulated
participants (the parsers are in `harness.commands.study`).

reaching (Table II): `--participants N` operator seeds, each under both controllers;
Wilcoxon rank-sum between the controllers (the paper: 61.9 +- 39.6 s traditional,
36.1 +- 15.4 s C-IAC, p = 0.004).

suture (Table III): 7 novices, 1 intermediate, 1 expert (`--novices/--intermediates/
--experts`), each suturing with both controllers; Wilcoxon signed-rank for the novices.
`--model PATH` is the recogniser C-IAC runs, to be trained on traditional recordings of
an operator who is not a participant (`ciac-harness dataset --seed 1001 ...`, then
`ciac-harness train ... --final`). `--quick` is a small version for a person to try
(3 novices, one throw each); the full study is a long run, not CI.

Both write a report folder (`--out`): summary.md with the paper's table beside the
harness's, results.json and the figures. It is written as `<out>.partial` and replaces
the previous folder whole when the study ends (`harness.atomic.atomic_folder`); with
`--keep-runs` the runs' recordings go there as they run. `--jobs N` runs participants in
parallel processes, `--cluster ADDRESS|local[:N]` on a Dask cluster (`harness.jobs`), with
the same results. Each run's result is kept in `--jobs-dir` (default `<out>.jobs/`, beside
the report folder, which is rebuilt whole) as it finishes, and the same command again
reruns only what is not there. Exit status 1 if any run did not complete.
"""
from __future__ import annotations

import argparse
import json
import sys

from harness.atomic import atomic_folder, write_atomic
from harness.cli_types import load_model_flag
from harness.exit_status import BadInput
from harness.jobs import Backend, Job, JobsFailed, run_jobs
from harness.jobs.store import JobStore
from harness.scenarios import ReachingTask, load_scenario
from harness.study.jobs import default_jobs_dir, reaching_study_jobs, suture_study_jobs
from harness.study.reaching import run_reaching
from harness.study.power import reaching_power, suture_power
from harness.study.report import write_reaching_report, write_suture_report
from harness.study.sizes import study_size
from harness.study.statistics import summarise_reaching, summarise_suture
from harness.study.suture import roster, run_suture_job, without_arrays
from harness.study.tables import novice_effects, novice_tests, reaching_effects, table_ii, table_iii
from harness.suture.task import SutureTask

def _store(args: argparse.Namespace) -> JobStore:
    return JobStore(args.jobs_dir or default_jobs_dir(args.out))


def _reached(job: Job, run: dict) -> None:
    print(f"seed {run['seed']:>4} {run['controller']:<11} {'completed' if run['completed'] else 'NOT completed'}, "
          f"trial times {', '.join(f'{t:.2f}' for t in run['trial_times_s'] if t is not None)} s", flush=True)


def main_reaching(args: argparse.Namespace) -> int:
    load_scenario(args.scenario, task=ReachingTask)  # a clear error now rather than in every worker
    backend = Backend.from_args(args)
    jobs = reaching_study_jobs(args.scenario, args.participants, args.first_seed)
    try:
        runs = run_jobs(run_reaching, jobs, backend, _store(args), on_done=_reached)
    except JobsFailed:
        return 1
    summary = {**summarise_reaching(runs), "power": reaching_power(runs)}
    meta = {"participants": args.participants, "first_seed": args.first_seed, "scenario": args.scenario}
    with atomic_folder(args.out, "results.json") as folder:
        write_reaching_report(runs, summary, folder, meta)
    print(table_ii(summary))
    print()
    print(reaching_effects(summary))
    print(f"\nreport in {args.out}/")
    if args.json:
        write_atomic(args.json, json.dumps({"runs": runs, "summary": summary}, indent=2).encode())
    return 0 if all(r["completed"] for r in runs) else 1


def _progress(job: Job, run: dict) -> None:
    perp = run["push_perpendicularity_deg"].get("mean")
    acc = run["online_accuracy"]
    p = job.payload.participant
    print(f"{p.name:>3} {p.skill:<12} {job.payload.controller:<11} "
          f"{'completed' if run['completed'] else 'NOT completed'} {run['throws_completed']} throws, "
          f"{run['sim_time_s']:.1f} s, Push perpendicularity "
          f"{'-' if perp is None else f'{perp:.1f}'} deg, online accuracy "
          f"{'-' if acc is None else f'{100 * acc:.1f} %'}, {run['real_time_factor']:.2f}x real time", flush=True)


def main_suture(args: argparse.Namespace) -> int:
    counts = study_size(args)
    scenario = load_scenario(args.scenario, task=SutureTask)  # clear errors now rather than in every worker
    try:
        scenario.task.throws_to_run(counts["throws"])
    except ValueError as error:
        raise BadInput(f"--throws: {error}") from None
    if args.model is not None:
        load_model_flag(args.model)  # the weights too, not only the header the flag's type read
    try:
        people = roster(counts["novices"], counts["intermediates"], counts["experts"], args.first_seed)
    except ValueError as error:
        raise BadInput(f"--novices/--intermediates/--experts: {error}") from None
    backend = Backend.from_args(args)
    if args.model is None:
        print("note: no --model; C-IAC uses the suture runner's default surgeme source", file=sys.stderr)
    try:  # a failed job raises through the folder, so the partial report is discarded
        with atomic_folder(args.out, "results.json") as folder:
            jobs = suture_study_jobs(args.scenario, people, args.model, counts["throws"],
                                     folder / "runs" if args.keep_runs else None, counts["time_limit"])
            print(f"{len(people)} participants x 2 controllers = {len(jobs)} runs on {backend.describe()}",
                  flush=True)
            runs = run_jobs(run_suture_job, jobs, backend, _store(args), on_done=_progress)
            # the name is the run's place in this roster, not part of what the store keys
            runs = [{**run, "participant": job.payload.participant.name} for run, job in zip(runs, jobs)]
            summary = {**summarise_suture(runs), "power": suture_power(runs)}
            meta = {"participants": {s: counts[f"{s}s"] for s in ("novice", "intermediate", "expert")},
                    "throws": counts["throws"] or "the scenario's", "first_seed": args.first_seed,
                    "scenario": args.scenario, "model": None if args.model is None else str(args.model)}
            write_suture_report(runs, summary, folder, meta)
    except JobsFailed:
        return 1
    print()
    print(table_iii(summary))
    print()
    print(novice_tests(summary))
    print()
    print(novice_effects(summary))
    print(f"\nreport in {args.out}/")
    if args.json:
        write_atomic(args.json, json.dumps({"runs": [without_arrays(r) for r in runs], "summary": summary},
                                           indent=2).encode())
    return 0 if all(r["completed"] for r in runs) else 1
