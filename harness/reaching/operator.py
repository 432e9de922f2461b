"""A reaching operator: minimum-jerk submovements towards targets seen on a delayed display.

The operator plans each submovement from what the display showed a display-delay ago,
with perception noise larger in depth (a 2D display) than across the image, and with
signal-dependent motor noise. When a submovement ends and the tool still looks off
target, a corrective submovement follows after a reaction time; once the tool looks on
target for a dwell time, the goal's next phase begins (insert, then the next goal). The
same model serves the target-reaching study and, later, the phases of a suture.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.operators.min_jerk import Submovement, fitts_duration
from harness.operators.skill import TREMOR_AXES, OperatorSkill


@dataclass(frozen=True)
class Goal:
    """Bring the tool tip to `point` (world frame), then push `insert_depth` along -z."""

    point: np.ndarray
    insert_depth: float = 0.0
    label: str = ""


@dataclass
class GoalProgress:
    """When the operator started a goal and finished it (reached, then inserted)."""

    goal: Goal
    started: float | None = None
    finished: float | None = None
    submovements: int = 0  # the primary movements and every correction


class ReachingOperator:
    """Drives one hand: `update(now, seen_tip)` gives the hand position and velocity.

    `R_world_hand` is the operator's learned visuomotor map (hand displacement to tool
    displacement direction, scale apart); `R_world_view` the display camera's rotation,
    along whose optical axis the depth noise acts.
    """

    def __init__(
        self,
        skill: OperatorSkill,
        R_world_hand: np.ndarray,
        scale: float,
        goals: list[Goal],
        hand_origin: np.ndarray,
        R_world_view: np.ndarray,
        seed: int = 0,
    ) -> None:
        self.skill = skill
        self.R_world_hand = np.asarray(R_world_hand, dtype=float)
        self.R_world_view = np.asarray(R_world_view, dtype=float)
        self.scale = scale
        self.progress = [GoalProgress(g) for g in goals]
        self._rng = np.random.default_rng(seed)
        self._hand = np.array(hand_origin, dtype=float)
        self._move: Submovement | None = None
        self._moves_in_phase = 0
        self._next_decision = skill.reaction_time
        self._dwell_until: float | None = None
        self._index = 0
        self._inserting = False
        if self.progress:
            self.progress[0].started = 0.0

    @property
    def done(self) -> bool:
        return self._index >= len(self.progress)

    @property
    def goal_index(self) -> int:
        """Index of the goal being worked on (len(goals) once done)."""
        return self._index

    def _aim(self) -> np.ndarray:
        goal = self.progress[self._index].goal
        if self._inserting:
            return goal.point - np.array([0.0, 0.0, goal.insert_depth])
        return goal.point

    def _hand_now(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        if self._move is None:
            return self._hand, np.zeros(3)
        return self._move.at(now)

    def _next_phase(self, now: float) -> None:
        progress = self.progress[self._index]
        self._moves_in_phase = 0
        if not self._inserting:
            if progress.goal.insert_depth > 0:
                self._inserting = True
                return
        progress.finished = now
        self._inserting = False
        self._index += 1
        if not self.done:
            self.progress[self._index].started = now

    def _plan(self, now: float, seen: np.ndarray) -> None:
        s = self.skill
        error = self._aim() - seen
        distance = float(np.linalg.norm(error))
        gain = 1.0 if self._moves_in_phase == 0 else s.correction_gain
        wanted = gain * error + self._rng.normal(0.0, s.motor_noise * distance / np.sqrt(3.0), 3)
        duration = fitts_duration(distance, s.target_width, s.fitts_a, s.fitts_b)
        origin = self._hand_now(now)[0].copy()
        self._move = Submovement(now, duration, origin, self.R_world_hand.T @ wanted / self.scale)
        self._moves_in_phase += 1
        self.progress[self._index].submovements += 1
        self._next_decision = now + duration + s.reaction_time

    def _decide(self, now: float, seen_tip: np.ndarray) -> None:
        s = self.skill
        separation = float(np.linalg.norm(self._aim() - seen_tip))
        lateral = s.lateral_noise + s.lateral_slope * separation
        depth = s.contact_noise if self._inserting else s.depth_noise + s.depth_slope * separation
        # perception errors live in the view: across the image and along the line of sight
        seen = seen_tip + self.R_world_view @ self._rng.normal(0.0, [lateral, lateral, depth])
        if self._dwell_until is not None:
            if now < self._dwell_until:
                return
            self._dwell_until = None
            self._next_phase(now)
            if self.done:
                return
        elif np.linalg.norm(self._aim() - seen) <= s.tolerance:
            self._dwell_until = now + s.dwell
            self._next_decision = self._dwell_until
            return
        self._plan(now, seen)

    def update(self, now: float, seen_tip: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Hand position and velocity (master frame, m and m/s) at `now`."""
        if not self.done and seen_tip is not None and now >= self._next_decision:
            self._decide(now, seen_tip)
        position, velocity = self._hand_now(now)
        s = self.skill
        w = 2 * math.pi * s.tremor_frequency
        tremor, tremor_rate = [], []
        for ratio, phase in TREMOR_AXES:
            angle = w * now * ratio + phase
            tremor.append(s.tremor_amplitude * math.sin(angle))
            tremor_rate.append(s.tremor_amplitude * w * ratio * math.cos(angle))
        return position + np.array(tremor), velocity + np.array(tremor_rate)
