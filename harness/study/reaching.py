"""The target-reaching study (paper, Table II): one operator seed per participant, both controllers.

The figures are the reach + insert time per entry point and in total, per controller,
and a Wilcoxon rank-sum test between the controllers' trial times (see `statistics`).
"""
from __future__ import annotations

from typing import Any

from harness.study.statistics import CONTROLLERS


def reaching_jobs(scenario: str, participants: int, first_seed: int) -> list[tuple[str, int, str]]:
    """(scenario, seed, controller) for every participant under both controllers."""
    if participants < 1:
        raise ValueError(f"--participants must be at least 1, got {participants}")
    return [(scenario, first_seed + i, c) for i in range(participants) for c in CONTROLLERS]


def run_reaching(job: tuple[str, int, str]) -> dict[str, Any]:
    """One participant's run under one controller, as the figures the statistics need."""
    from harness.reaching.runner import run_scenario
    from harness.scenarios import load_scenario

    scenario_name, seed, controller = job
    result = run_scenario(load_scenario(scenario_name), seed=seed, controller=controller)
    return {
        "seed": seed,
        "controller": controller,
        "completed": result.completed,
        "trial_times_s": [e.trial_time_s for e in result.entry_points],
        "reach_times_s": [e.reach_time_s for e in result.entry_points],
        "success": [e.success for e in result.entry_points],
        "wall_s": result.wall_time_s,
        "sim_s": result.sim_time_s,
    }
