"""Metrics of a target-reaching run, measured on the ground truth (pybullet), not on what
the controller believes: reach time (first time the true tip is at the entry point: within
the tolerance across the tissue plane, touching or below it), trial time (start to the operator's declared completion of reach and
insertion, the paper's button press), and the error at completion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.reaching.operator import Goal, GoalProgress


@dataclass
class EntryPointResult:
    label: str
    distance_mm: float
    point_mm: list[float]  # the entry point, world frame
    reach_time_s: float | None
    trial_time_s: float | None
    lateral_error_mm: float | None
    depth_mm: float | None
    success: bool
    submovements: int  # the operator's primary movements and corrections, reach and insert


class ReachTracker:
    """Follows the true tip against the operator's current goal, one tick at a time.

    Entry points lie on the tissue surface, so a goal's own height is the surface."""

    def __init__(self, goals: list[Goal], tolerance: float) -> None:
        self.goals = goals
        self.tolerance = tolerance
        self._first_within: dict[int, float] = {}

    def update(self, now: float, goal_index: int, tip: np.ndarray) -> None:
        """The tip is at the mark once it is within the tolerance of it across the tissue
        plane and no higher than the tolerance above the mark (touching or inserted)."""
        if goal_index in self._first_within:
            return
        mark = self.goals[goal_index].point
        dx, dy = float(tip[0] - mark[0]), float(tip[1] - mark[1])
        if dx * dx + dy * dy <= self.tolerance**2 and tip[2] <= mark[2] + self.tolerance:
            self._first_within[goal_index] = now

    def result(self, index: int, progress: GoalProgress, distance: float,
               tip_at_finish: np.ndarray | None) -> EntryPointResult:
        goal, started = progress.goal, progress.started
        within = self._first_within.get(index)
        reach = None if within is None or started is None else within - started
        trial = None if progress.finished is None or started is None else progress.finished - started
        lateral = depth = None
        success = False
        if tip_at_finish is not None:
            lateral = float(np.linalg.norm(tip_at_finish[:2] - goal.point[:2])) * 1e3
            depth = float(goal.point[2] - tip_at_finish[2]) * 1e3
            success = lateral <= self.tolerance * 1e3 and depth >= 0.5 * goal.insert_depth * 1e3
        return EntryPointResult(goal.label, distance * 1e3, (goal.point * 1e3).tolist(), reach, trial, lateral,
                                depth, success, progress.submovements)
