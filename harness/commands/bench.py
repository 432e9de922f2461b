"""`ciac-harness bench`: how fast the lock-step harness runs (`harness.benchmarks.lockstep`),
as ratios and medians, printed and never compared with a threshold."""
from __future__ import annotations

import argparse

from harness.cli_types import non_negative_int, output_file


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="real-time factor and per-part timings of a target-reaching run")
    parser.add_argument("--scenario", default="target-reaching")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--json", type=output_file, default=None)
    parser.add_argument("--floor-ticks", type=non_negative_int, default=5000, help="ticks of the real-parts floor (0: skip it)")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import json

    from harness.atomic import write_atomic
    from harness.benchmarks.lockstep import lockstep_figures

    figures = lockstep_figures(args.scenario, args.seed, args.floor_ticks)
    for key, value in figures.items():
        print(f"{key:32s} {value:.3f}" if isinstance(value, float) else f"{key:32s} {value}")
    if args.json:
        write_atomic(args.json, json.dumps(figures, indent=2).encode())
    return 0
