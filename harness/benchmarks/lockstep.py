"""How fast the lock-step harness runs (`ciac-harness bench`), as ratios and medians.

It runs the bundled target-reaching scenario once with every link real and gives the
real-time factor, the controller's `update()` median and p99, the time spent in the
PSM emulators and pybullet alone, and the ratio of the whole run to that physics-only
time. Then the floor of the real parts alone (`harness.benchmarks.speed_floor`): loopback
TCP, the joint buses and pybullet with no logic around them, the real-time factor that
floor bounds, and the µs per tick the harness's and controller's Python add on top.
"""
from __future__ import annotations

import numpy as np

from harness.benchmarks.speed_floor import measure_floor
from harness.reaching.runner import run_scenario
from harness.scenarios import ReachingTask, load_scenario


def _us(values: list[float], q: float) -> float:
    return float(np.percentile(values, q) * 1e6)


def lockstep_figures(scenario_name: str = "target-reaching", seed: int = 1, floor_ticks: int = 5000) -> dict:
    """The run's timings and, unless `floor_ticks` is 0, the real parts' floor under them."""
    scenario = load_scenario(scenario_name, task=ReachingTask)
    result = run_scenario(scenario, seed=seed, out_dir=None, profile=True)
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
    if floor_ticks > 0:
        figures.update(measure_floor(floor_ticks))
        figures["logic_us_per_tick"] = result.wall_time_s / result.ticks * 1e6 - figures["floor_total_us"]
    return figures
