"""`ciac-harness bench`: how fast the lock-step harness runs, as ratios and medians.

It runs the bundled target-reaching scenario once with every link real and prints the
real-time factor, the controller's `update()` median and p99, the time spent in the
PSM emulators and pybullet alone, and the ratio of the whole run to that physics-only
time. Then the floor of the real parts alone (`harness.speed_floor`): loopback TCP, the
joint buses and pybullet with no logic around them, the real-time factor that floor
bounds, and the µs per tick the harness's and controller's Python add on top. Figures
are printed, never compared with a threshold.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from harness.atomic import write_atomic
from harness.cli_types import non_negative_int, output_file
from harness.reaching.runner import run_scenario
from harness.reaching.task import ReachingTask
from harness.scenarios import load_scenario
from harness.speed_floor import measure_floor


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="real-time factor and per-part timings of a target-reaching run")
    parser.add_argument("--scenario", default="target-reaching")
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--json", type=output_file, default=None)
    parser.add_argument("--floor-ticks", type=non_negative_int, default=5000, help="ticks of the real-parts floor (0: skip it)")
    parser.set_defaults(func=main)


def _us(values: list[float], q: float) -> float:
    return float(np.percentile(values, q) * 1e6)


def main(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, task=ReachingTask)
    result = run_scenario(scenario, seed=args.seed, out_dir=None, profile=True)
    profile = result.profile
    physics_total = float(np.sum(profile.physics))
    figures = {
        "scenario": scenario.name,
        "simulated_s": result.sim_time_s,
        "wall_s": result.wall_time_s,
        "real_time_factor": result.real_time_factor,
        "ticks": result.ticks,
        "controller_update_median_us": _us(profile.controller, 50),
        "controller_update_p99_us": _us(profile.controller, 99),
        "master_links_median_us": _us(profile.masters, 50),
        "physics_median_us": _us(profile.physics, 50),
        "physics_only_s": physics_total,
        "physics_only_real_time_factor": result.sim_time_s / physics_total,
        "run_to_physics_ratio": result.wall_time_s / physics_total,
    }
    if args.floor_ticks > 0:
        figures.update(measure_floor(args.floor_ticks))
        figures["logic_us_per_tick"] = result.wall_time_s / result.ticks * 1e6 - figures["floor_total_us"]
    for key, value in figures.items():
        print(f"{key:32s} {value:.3f}" if isinstance(value, float) else f"{key:32s} {value}")
    if args.json:
        write_atomic(args.json, json.dumps(figures, indent=2).encode())
    return 0
