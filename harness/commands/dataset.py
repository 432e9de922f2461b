"""`ciac-harness dataset`: a labelled STITCHES-layout dataset from simulated suturing.

`--operator expert|intermediate|novice --recordings N --out DIR [--seed S] [--jobs J |
--cluster ADDRESS|local[:N]] [--throws T]` runs N traditional-teleoperation sutures (operator seeds S, S+1, ...)
and writes each as `DIR/Suture_<Operator><seed>.txt` (`harness.datasets.writer`), each read
back bit for bit, with `DIR/dataset.json`. The default seeds start at 1001, out of the
study's participant range (1..9), so a model trained on the default dataset comes from an
operator who is not a participant.
"""
from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any

from harness.cli_defaults import CLUSTER_HELP
from harness.cli_types import non_negative_int, output_folder, positive_float, positive_int
from harness.exit_status import BadInput, ExitStatus

if TYPE_CHECKING:
    from harness.jobs import Job

SKILLS = ("expert", "intermediate", "novice")
DEFAULT_FIRST_SEED = 1001


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("dataset", help="record a labelled STITCHES-layout dataset from simulated sutures")
    parser.add_argument("--operator", choices=SKILLS, required=True, help="skill level of the simulated operator")
    parser.add_argument("--recordings", type=positive_int, default=10)
    parser.add_argument("--out", type=output_folder, required=True, help="folder for the *.txt recordings")
    parser.add_argument("--seed", type=non_negative_int, default=DEFAULT_FIRST_SEED, help="first operator seed")
    parser.add_argument("--jobs", type=positive_int, default=1, help="parallel processes")
    parser.add_argument("--cluster", help=CLUSTER_HELP)
    parser.add_argument("--throws", type=positive_int, help="throws per recording (default: the scenario's)")
    parser.add_argument("--scenario", default="four-throw-suture")
    parser.add_argument("--time-limit", type=positive_float,
                        help="s of simulated time per recording (default: the scenario's)")
    parser.add_argument("--keep-incomplete", action="store_true",
                        help="also write recordings that ran out of time (default: only completed sutures)")
    parser.set_defaults(func=main)


def _job(payload: tuple[str, str, int, int | None, float | None], args: argparse.Namespace) -> Job:
    """One recording as a runner job, named by its recording."""
    from harness.datasets.writer import recording_name
    from harness.jobs import Job

    _, operator, seed, throws, time_limit = payload
    options = "".join(f" --{k} {v}" for k, v in (("throws", throws), ("time-limit", time_limit)) if v is not None)
    return Job(recording_name(operator, seed), payload, seed=seed,
               rerun=f"ciac-harness dataset --operator {operator} --recordings 1 --seed {seed} --scenario "
                     f"{args.scenario}{options} --out {args.out}")


def main(args: argparse.Namespace) -> int:
    from harness.datasets import DatasetError
    from harness.datasets.writer import record, write_manifest, write_run
    from harness.jobs import Backend, JobsFailed, run_jobs
    from harness.scenarios import load_scenario
    from harness.suture.task import SutureTask

    scenario = load_scenario(args.scenario, task=SutureTask)  # a clear error now rather than in every worker
    try:
        scenario.task.throws_to_run(args.throws)
    except ValueError as error:
        raise BadInput(f"--throws: {error}") from None
    jobs = [(args.scenario, args.operator, args.seed + i, args.throws, args.time_limit)
            for i in range(args.recordings)]
    backend = Backend.from_args(args)
    entries: list[dict[str, Any]] = []
    incomplete: list[str] = []

    def done(job: Job, run: dict[str, Any]) -> None:  # written as each run ends: a long job keeps its part
        if run["completed"] or args.keep_incomplete:
            entries.append(write_run(args.out, run))
        if not run["completed"]:
            incomplete.append(run["name"])
        print(f"{run['name']}: {'completed' if run['completed'] else 'NOT completed'}, "
              f"{run['throws_completed']} throws, {run['sim_time_s']:.1f} s simulated, "
              f"{len(run['labels'])} rows, {run['real_time_factor']:.2f}x real time", flush=True)

    try:
        run_jobs(record, [_job(j, args) for j in jobs], backend, on_done=done)
        if not entries:
            raise DatasetError(f"no recording completed: {', '.join(incomplete)} (--keep-incomplete writes them)")
        entries.sort(key=lambda e: e["seed"])
        write_manifest(args.out, entries, {"operator": args.operator, "controller": "traditional",
                                                      "scenario": args.scenario, "throws": args.throws,
                                                      "seeds": [j[2] for j in jobs], "time_limit": args.time_limit,
                                                      "incomplete": incomplete})
    except (DatasetError, ValueError) as exc:  # the input was checked above: this is the runs' own outcome
        print(f"error: {exc}", file=sys.stderr)
        return ExitStatus.FAILED
    except JobsFailed:
        return ExitStatus.FAILED
    rows = sum(e["rows"] for e in entries)
    print(f"wrote {len(entries)} recordings ({rows} rows at 20 Hz, {rows / 20:.0f} s) to {args.out}/, "
          "each read back bit for bit by the STITCHES reader")
    print(f"train with: ciac-harness train --dataset stitches:{args.out} --folds {min(5, len(entries))} --out MODEL_DIR")
    if incomplete:
        what = "written with the throws done" if args.keep_incomplete else "left out"
        print(f"warning: not completed ({what}): {', '.join(sorted(incomplete))}", file=sys.stderr)
    return 0 if not incomplete else 1
