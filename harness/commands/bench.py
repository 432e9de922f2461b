"""`ciac-harness bench`: how fast the lock-step harness runs (`harness.benchmarks.lockstep`),
as ratios, medians, a per-part table and the run's CPU by thread and process, printed and
never compared with a threshold."""
from __future__ import annotations

import argparse

from harness.cli_types import model_file, non_negative_int, output_file, positive_float


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="real-time factor and per-part timings of a lock-step run")
    parser.add_argument("--scenario", default="target-reaching",
                        help="bundled scenario name (target-reaching, four-throw-suture) or a YAML path")
    parser.add_argument("--controller", choices=["traditional", "ciac"], default="traditional")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--json", type=output_file, default=None)
    parser.add_argument("--floor-ticks", type=non_negative_int, default=5000, help="ticks of the real-parts floor (0: skip it)")
    parser.add_argument("--time-limit", type=positive_float, default=None, metavar="S",
                        help="simulated s before the run is cut (default: the scenario's)")
    suture = parser.add_argument_group("suture scenarios")
    suture.add_argument("--skill", choices=["novice", "intermediate", "expert"], default="expert")
    suture.add_argument("--model", type=model_file, default=None,
                        help="surgeme model file of the classifier (default: the bundled harness/models/suture-expert.srm)")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import json

    from harness.atomic import write_atomic
    from harness.benchmarks.lockstep import cpu_lines, lockstep_figures, part_lines

    figures = lockstep_figures(args.scenario, args.seed, args.floor_ticks, args.controller, args.skill, args.model,
                               args.time_limit)
    for key, value in figures.items():
        if key not in ("parts", "cpu"):
            print(f"{key:32s} {value:.3f}" if isinstance(value, float) else f"{key:32s} {value}")
    print("\n".join(part_lines(figures["parts"])))
    print("\n".join(cpu_lines(figures["cpu"])))
    if args.json:
        write_atomic(args.json, json.dumps(figures, indent=2).encode())
    return 0
