"""`ciac-harness run SCENARIO`: one lock-step run with a result table and a report folder.

The scenario's `task.kind` picks the task (`harness.task_kinds`): target reaching
(`harness.reaching.runner.run_scenario`) or the suture (`harness.suture.runner.run_suture`,
which also takes the operator's skill, a recogniser model file and the number of throws).
The run and its report go into `<out>.partial`, which replaces the report folder when the
run ends, completed or not (`completed` in result.json says which); a run that raises
leaves the previous folder as it was (`harness.atomic.atomic_folder`).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from harness.cli_defaults import DEFAULT_PORT
from harness.cli_types import (int_at_least, model_file, non_negative_float, non_negative_int, output_file, output_folder,
                               positive_int)
from harness.exit_status import BadInput


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run a scenario lock-step and write a report folder")
    parser.add_argument("scenario", help="bundled scenario name (target-reaching, four-throw-suture) or a YAML path")
    parser.add_argument("--controller", choices=["traditional", "ciac"], default="traditional")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--out", type=output_folder, default=None,
                        help="report folder (default reports/<scenario>-<controller>-s<seed>)")
    parser.add_argument("--json", type=output_file, default=None, help="also write the figures to this file")
    parser.add_argument("--record-images", type=non_negative_float, default=10.0, metavar="RATE",
                        help="endoscope images recorded per second of capture time (default 10; 0: none)")
    parser.add_argument("--live", type=int_at_least(0), nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"stream the run to Foxglove on ws://127.0.0.1:PORT (default {DEFAULT_PORT}; 0: any free port)")
    suture = parser.add_argument_group("suture scenarios")
    suture.add_argument("--skill", choices=["novice", "intermediate", "expert"], default="expert")
    suture.add_argument("--model", type=model_file, default=None,
                        help="recogniser model file: C-IAC follows the online classifier (default: the ground truth)")
    suture.add_argument("--throws", type=positive_int, default=None, help="run only the first N throws")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from harness.atomic import atomic_folder, write_atomic
    from harness.live import live_view
    from harness.recording import RECORDING
    from harness.scenarios import load_scenario
    from harness.task_kinds import task_kind

    scenario = load_scenario(args.scenario)
    out = args.out or Path("reports") / f"{scenario.name}-{args.controller}-s{args.seed}"
    kind = task_kind(scenario.task.kind)
    for flag, value in (("--model", args.model), ("--throws", args.throws)):
        if value is not None and flag[2:] not in kind.options:
            raise BadInput(f"{flag}: only for suture scenarios; {args.scenario} is {scenario.task.kind}")
    if "throws" in kind.options:
        try:
            scenario.task.throws_to_run(args.throws)
        except ValueError as error:
            raise BadInput(f"--throws: {error}") from None
    options = {name: getattr(args, name) for name in sorted(kind.options)}
    with live_view(args.live) as live, atomic_folder(out, RECORDING) as folder:
        result = kind.run(scenario, args.seed, controller=args.controller, out_dir=folder,
                          record_images=args.record_images, live=live, **options)
        result = dataclasses.replace(result, recording=str(out / RECORDING))  # where the folder goes
        kind.write_report(result, folder)
    print(kind.result_table(result))
    print(f"\n{result.sim_time_s:.1f} s simulated in {result.wall_time_s:.1f} s wall "
          f"({result.real_time_factor:.2f}x real time); report in {out}/")
    if args.json:
        write_atomic(args.json, json.dumps(result.to_json(), indent=2).encode())
    return 0 if result.completed else 1
