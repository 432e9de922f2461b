"""The four-throw suture study (paper, Table III) with simulated participants.

As in the paper: 7 novices, 1 intermediate and 1 expert, each suturing once with
traditional teleoperation and once with C-IAC, with the same operator seed, so the
pairs differ only in the controller. Participants take consecutive seeds from
`first_seed`; the recogniser C-IAC uses (`model`) should be trained on traditional
recordings of an operator outside that range (`ciac-harness dataset --seed 1001`),
as the paper trained on STITCHES from a user who was not a participant.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.recognition.features import KINEMATIC_COLUMNS_PER_DEVICE
from harness.study.statistics import CONTROLLERS, SKILLS

#: 0-based columns of the tool-tip positions in the 76-column rows (PSM left, PSM right).
PSM_POSITION_COLUMNS = {"PSM2 (left)": 2 * KINEMATIC_COLUMNS_PER_DEVICE,
                        "PSM1 (right)": 3 * KINEMATIC_COLUMNS_PER_DEVICE}


@dataclass(frozen=True)
class Participant:
    name: str
    skill: str
    seed: int


@dataclass(frozen=True)
class SutureJob:
    scenario: str
    participant: Participant
    controller: str
    model: str | None
    throws: int | None
    out_dir: str | None
    time_limit: float | None = None


def roster(novices: int = 7, intermediates: int = 1, experts: int = 1, first_seed: int = 1) -> list[Participant]:
    """The participants, named N1.., I1.., E1.., with consecutive seeds from `first_seed`."""
    counts = dict(zip(SKILLS, (novices, intermediates, experts)))
    if any(n < 0 for n in counts.values()) or not sum(counts.values()):
        raise ValueError(f"participant counts must be >= 0 and not all 0, got {counts}")
    people, seed = [], first_seed
    for skill, n in counts.items():
        for i in range(n):
            people.append(Participant(f"{skill[0].upper()}{i + 1}", skill, seed))
            seed += 1
    return people


def suture_jobs(scenario: str, participants: list[Participant], model: Path | None, throws: int | None,
                out_dir: Path | None, time_limit: float | None = None) -> list[SutureJob]:
    """One job per participant and controller (traditional first)."""
    return [SutureJob(scenario, p, c, None if model is None else str(model), throws,
                      None if out_dir is None else str(out_dir / f"{p.name}-{c}"), time_limit)
            for p in participants for c in CONTROLLERS]


def timeline_arrays(timeline: Any) -> dict[str, np.ndarray]:
    """The runner's 20 Hz timeline as arrays time, truth, predicted (-1: undecided), lambda."""
    if isinstance(timeline, Mapping):
        columns = {k: timeline[k] for k in ("time", "truth", "predicted", "lambda")}
    else:
        rows = list(timeline)
        columns = {k: [row[i] for row in rows] for i, k in enumerate(("time", "truth", "predicted", "lambda"))}
    out = {"time": np.asarray(columns["time"], dtype=float)}
    for key in ("truth", "predicted"):
        out[key] = np.array([-1 if v is None else int(v) for v in columns[key]], dtype=np.int64)
    out["lambda"] = np.asarray([np.nan if v is None else v for v in columns["lambda"]], dtype=float)
    return out


def run_suture_job(job: SutureJob) -> dict[str, Any]:
    """One participant's suture under one controller: the figures, the timeline and the tips."""
    from harness.scenarios import load_scenario
    from harness.suture.runner import run_suture

    p = job.participant
    scenario = load_scenario(job.scenario)
    if job.time_limit is not None:
        scenario = scenario.model_copy(update={"time_limit": job.time_limit})
    result = run_suture(scenario, p.seed, controller=job.controller, skill=p.skill,
                        out_dir=None if job.out_dir is None else Path(job.out_dir),
                        model=None if job.model is None else Path(job.model), throws=job.throws)
    kinematics = np.asarray(result.kinematics_20hz, dtype=float)
    return {
        "participant": p.name, "skill": p.skill, "seed": p.seed, "controller": job.controller,
        "completed": bool(result.completed), "throws_completed": int(result.throws_completed),
        "total_time_s": float(result.total_time_s) if result.completed else None,
        "sim_time_s": float(result.sim_time_s), "throw_times_s": [float(t) for t in result.throw_times_s],
        "surgeme_times_s": {k: float(v) for k, v in result.surgeme_times_s.items()},
        "push_perpendicularity_deg": dict(result.push_perpendicularity_deg),
        "online_accuracy": None if result.online_accuracy is None else float(result.online_accuracy),
        "lambda_stats": result.lambda_stats, "real_time_factor": float(result.real_time_factor),
        "timeline": timeline_arrays(result.timeline),
        "tips": {arm: kinematics[:, c:c + 3] for arm, c in PSM_POSITION_COLUMNS.items()},  # in each PSM's base
    }


def without_arrays(run: dict[str, Any]) -> dict[str, Any]:
    """A run's figures for results.json (the timeline and tip paths go into the figures)."""
    return {k: v for k, v in run.items() if k not in ("timeline", "tips")}
