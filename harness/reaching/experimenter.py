"""The experimenter of the paper's target-reaching study, as the harness plays it.

In the study the Push paradigm applied throughout every C-IAC trial, and the
experimenter's button marked each trial's end. Here the experimenter is a
`SurgemeSource` that says Push while the operator works on an entry point and Other while
the operator returns to the start pose (no assistance between trials), and it presses
`next_trial` on the assistance when a new entry point begins.
"""
from __future__ import annotations

from controller.ciac_assist import CiacAssistance
from controller.surgeme import Surgeme
from harness.reaching.operator import ReachingOperator


class ReachingExperimenter:
    """Surgeme source and trial button for a target-reaching run."""

    def __init__(self, operator: ReachingOperator, entry_goals: set[int]) -> None:
        self.operator = operator
        self.entry_goals = entry_goals
        self.assistance: CiacAssistance | None = None
        self._goal: int | None = None

    def current(self, now: float) -> Surgeme | None:
        return Surgeme.PUSH if self.operator.goal_index in self.entry_goals else Surgeme.OTHER

    def watch(self, now: float) -> None:
        """Press the trial button when the operator starts a new entry point."""
        goal = self.operator.goal_index
        if goal != self._goal:
            self._goal = goal
            if goal in self.entry_goals and self.assistance is not None:
                self.assistance.next_trial(now)
