"""`ciac-harness bench-intent`: does the IAC estimate beat the delayed master on reaching?
(`harness.benchmarks.intent`). Exit status 1 if it is not nearer at 25, 50 and 75 % of the
movement: an accuracy claim, not a timing."""
from __future__ import annotations

import argparse

from harness.cli_types import non_negative_float, non_negative_int, output_file, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench-intent", help="IAC target estimate vs the delayed master on reaching")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--repeats", type=positive_int, default=3, help="passes over the 4 x 4 distance/duration grid")
    parser.add_argument("--delay", type=non_negative_float, default=0.05, help="teleoperation delay, s (default 0.05)")
    parser.add_argument("--json", type=output_file, metavar="FILE", help="write the figures there")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import json

    from harness.atomic import write_atomic
    from harness.benchmarks.intent import FRACTIONS, blender_step_times, run_benchmark

    result = run_benchmark(seed=args.seed, repeats=args.repeats, delay=args.delay)
    med = result["median_distance_m"]
    print(f"{result['reaches']} minimum-jerk reaches, {args.delay * 1e3:.0f} ms delay, seed {args.seed}")
    print("movement  estimate (mm)  delayed master (mm)  ratio")
    for f in FRACTIONS:
        e, m = med["estimate"][f] * 1e3, med["master"][f] * 1e3
        print(f"{f * 100:5.0f} %  {e:13.2f}  {m:19.2f}  {e / m:5.2f}")
    print(f"estimate nearer than the delayed master at 25/50/75 %: {'yes' if result['nearer'] else 'NO'}")
    steps = result["step_median_s"]
    ratio = steps["filterpy"] / steps["scalar"]
    print(
        f"filter step median: filterpy {steps['filterpy'] * 1e6:.1f} us, scalar {steps['scalar'] * 1e6:.1f} us "
        f"(filterpy / scalar {ratio:.1f}); largest difference {result['backend_max_difference_m']:.2e} m"
    )
    blender = blender_step_times()
    result["blender_step_median_s"] = blender
    print("CiacBlender.step median (Push): " + ", ".join(f"{k} {v * 1e6:.1f} us" for k, v in blender.items()))
    if args.json:
        serialisable = {**result, "median_distance_m": {k: {str(f): v for f, v in d.items()} for k, d in med.items()}}
        write_atomic(args.json, json.dumps(serialisable, indent=2).encode())
    return 0 if result["nearer"] else 1
