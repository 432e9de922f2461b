"""How fast the lock-step harness runs (`ciac-harness bench`), as ratios and medians.

It runs one bundled scenario once with every link real: target reaching, or the four-throw
suture with everything on (the endoscope at 30 Hz with the needle drawn, the classifier at
20 Hz from a model file, the Beta confidence), with either controller. It gives the
real-time factor, the controller's `update()` median and p99, the time the PSM emulators
and pybullet take on the tick's path and the ratio of the whole run to it (where the world
steps on its own thread while the controller runs, `harness.lockstep.rig`, that is the
arms' servo cycles and whatever of the step outlasts the update), and `parts`: where a
tick goes, per part (median per tick or per job, and total s), the tick's own parts and the
workers' jobs beside it (`PARTS`). Then the floor of the real parts alone
(`harness.benchmarks.speed_floor`): loopback TCP, the joint buses and pybullet with no
logic around them, the real-time factor that floor bounds, and the µs per tick the
harness's and controller's Python add on top. Last, `cpu`: the run's CPU time by thread and
process per simulated second (`harness.lockstep.cpu_use`), and the real-time factor the
machine's cores bound it to (cores / CPU s per simulated s): how near the run came to it
says whether waiting or work holds it back. A thread that polls counts its polling: in a
run without the camera process the world's step thread polls between steps
(`harness.emulators.psm.IDLE_SPIN`), so there the bound is its wall time's, not its work's;
in the camera process OpenCV's pool threads busy-wait between parallel sections.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from harness.benchmarks.speed_floor import measure_floor
from harness.lockstep.cpu_use import RunCpu, usable_cores
from harness.lockstep.rig import TickProfile
from harness.scenarios import load_scenario
from harness.suture.task import SutureTask

#: (label, TickProfile field, per what): the tick's parts, then the workers' jobs beside it
PARTS = (
    ("controller update", "controller", "tick"),
    ("sigma.7 links", "masters", "tick"),
    ("PSM emulators + physics", "physics", "tick"),
    ("camera on the tick", "camera", "tick"),
    ("task / operator", "task", "tick"),
    ("whole tick", "tick", "tick"),
    ("camera render (process)", "render", "frame"),
    ("marker detection (worker)", "detect", "frame"),
    ("recogniser job (worker)", "recognition", "sample"),  # features, window, forward pass
)


def _us(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q) * 1e6) if len(values) else float("nan")


def parts(profile: TickProfile) -> dict[str, dict[str, float | int | str]]:
    """Per part of `PARTS`: how many, per what, the median in µs and the total in s."""
    table = {}
    for label, name, per in PARTS:
        values = getattr(profile, name)
        table[label] = {"per": per, "count": len(values), "median_us": _us(values, 50),
                        "total_s": float(np.sum(values)) if len(values) else 0.0}
    return table


def part_lines(table: dict[str, dict]) -> list[str]:
    """`parts` as a printed table."""
    lines = [f"{'part':34s} {'per':>6s} {'count':>8s} {'median us':>10s} {'total s':>9s}"]
    for label, row in table.items():
        lines.append(f"{label:34s} {row['per']:>6s} {row['count']:8d} {row['median_us']:10.1f} {row['total_s']:9.3f}")
    return lines


def cpu_table(cpu: RunCpu, simulated_s: float) -> dict[str, dict[str, float]]:
    """Per thread or process of the run: CPU s and ms per simulated s."""
    return {label: {"cpu_s": seconds, "ms_per_simulated_s": 1e3 * seconds / simulated_s}
            for label, seconds in cpu.seconds.items()}


def cpu_lines(table: dict[str, dict[str, float]]) -> list[str]:
    """`cpu_table` as a printed table."""
    lines = [f"{'CPU by thread or process':40s} {'CPU s':>8s} {'ms per simulated s':>19s}"]
    for label, row in table.items():
        lines.append(f"{label:40s} {row['cpu_s']:8.3f} {row['ms_per_simulated_s']:19.1f}")
    return lines


def _run(scenario_name: str, seed: int, controller: str, skill: str, model: Path | None, time_limit: float | None):
    scenario = load_scenario(scenario_name)
    if time_limit is not None:
        scenario = scenario.model_copy(update={"time_limit": time_limit})
    if isinstance(scenario.task, SutureTask):
        from harness.commands.emulate import BUNDLED_MODEL
        from harness.suture.runner import run_suture

        return scenario, run_suture(scenario, seed, controller, skill, model=model or BUNDLED_MODEL, profile=True)
    from harness.reaching.runner import run_scenario

    return scenario, run_scenario(scenario, seed=seed, out_dir=None, controller=controller, profile=True)


def lockstep_figures(scenario_name: str = "target-reaching", seed: int = 1, floor_ticks: int = 5000,
                     controller: str = "traditional", skill: str = "expert", model: Path | None = None,
                     time_limit: float | None = None) -> dict:
    """The run's timings and, unless `floor_ticks` is 0, the real parts' floor under them.
    `skill` and `model` (default: the bundled expert model) are the suture's; `time_limit`
    cuts the run short (simulated s)."""
    scenario, result = _run(scenario_name, seed, controller, skill, model, time_limit)
    profile = result.profile
    physics_total = float(np.sum(profile.physics))
    ticks = len(profile.tick)
    figures = {
        "scenario": scenario.name,
        "controller": controller,
        "simulated_s": result.sim_time_s,
        "wall_s": result.wall_time_s,
        "real_time_factor": result.real_time_factor,
        "ticks": ticks,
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
        figures["logic_us_per_tick"] = result.wall_time_s / ticks * 1e6 - figures["floor_total_us"]
    figures["parts"] = parts(profile)
    cpu_per_s, cores = profile.cpu.total_s / result.sim_time_s, usable_cores()
    figures.update(cores=cores, cpu_s_per_simulated_s=cpu_per_s, cpu_bound_real_time_factor=cores / cpu_per_s,
                   cpu=cpu_table(profile.cpu, result.sim_time_s))
    return figures
