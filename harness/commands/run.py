"""`ciac-harness run SCENARIO`: one lock-step run with a result table and a report folder.

Target reaching runs through `harness.runner.run_scenario`; a suture scenario
(`task.kind: four_throw_suture`) through `harness.suture.runner.run_suture`, which also
takes the operator's skill, a recogniser model file and the number of throws. The run
and its report go into `<out>.partial`, which replaces the report folder when the run
ends, completed or not (`completed` in result.json says which); a run that raises leaves
the previous folder as it was (`harness.atomic.atomic_folder`).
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
    from harness.report import result_table, write_report
    from harness.runner import run_scenario
    from harness.scenarios import load_scenario
    from harness.suture.task import SutureTask

    scenario = load_scenario(args.scenario)
    out = args.out or Path("reports") / f"{scenario.name}-{args.controller}-s{args.seed}"
    if isinstance(scenario.task, SutureTask):
        return _suture(args, scenario, out)
    for flag, value in (("--model", args.model), ("--throws", args.throws)):
        if value is not None:
            raise BadInput(f"{flag}: only for suture scenarios; {args.scenario} is {scenario.task.kind}")
    with live_view(args.live) as live, atomic_folder(out, RECORDING) as folder:
        result = run_scenario(scenario, seed=args.seed, out_dir=folder, controller=args.controller,
                              record_images=args.record_images, live=live)
        result = dataclasses.replace(result, recording=str(out / RECORDING))  # where the folder goes
        write_report(result, folder)
    print(result_table(result))
    print(f"\n{result.sim_time_s:.1f} s simulated at {result.real_time_factor:.1f}x real time; report in {out}/")
    if args.json:
        write_atomic(args.json, json.dumps(result.to_json(), indent=2).encode())
    return 0 if result.completed else 1


def _suture(args: argparse.Namespace, scenario, out: Path) -> int:
    from controller.recognition.model import ModelFileError
    from harness.atomic import atomic_folder, write_atomic
    from harness.live import live_view
    from harness.recording import RECORDING
    from harness.suture.report import result_table as suture_table
    from harness.suture.report import write_suture_run_report
    from harness.suture.runner import run_suture

    try:
        scenario.task.throws_to_run(args.throws)
    except ValueError as error:
        raise BadInput(f"--throws: {error}") from None
    with live_view(args.live) as live, atomic_folder(out, RECORDING) as folder:
        try:
            result = run_suture(scenario, seed=args.seed, controller=args.controller, skill=args.skill,
                                out_dir=folder, model=args.model, throws=args.throws,
                                record_images=args.record_images, live=live)
        except ModelFileError as error:  # the weights, which the flag's header check does not load
            raise BadInput(f"--model: {error}") from None
        result = dataclasses.replace(result, recording=str(out / RECORDING))
        write_suture_run_report(result, folder)
    print(suture_table(result))
    print(f"\n{result.sim_time_s:.1f} s simulated in {result.wall_time_s:.1f} s wall "
          f"({result.real_time_factor:.2f}x real time); report in {out}/")
    if args.json:
        write_atomic(args.json, json.dumps(result.to_json(), indent=2).encode())
    return 0 if result.completed else 1
