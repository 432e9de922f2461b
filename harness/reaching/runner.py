"""Target reaching on the lock-step rig: the `Task` that `harness.lockstep.episode.run_episode`
runs, and `run_scenario`, which runs it.

PSM1 reaches each entry point on the tissue and inserts; the operator sees the tool tip on
the display a display delay late; PSM2 stays parked. With C-IAC the experimenter's console
says Push while the operator works on an entry point. The metrics are measured on the
ground truth (`harness.reaching.metrics`).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from controller.registration import keydot_in_psm1
from controller.teleop import R_CAMERA_MASTER
from firmware_io.sigma7 import Sigma7State
from harness.foxglove_channels import RunChannels
from harness.lockstep.episode import run_episode
from harness.lockstep.records import record_arms, record_ciac
from harness.lockstep.rig import Rig, TickProfile, aim_joints, aligned_hands, hand_state
from harness.lockstep.scenario_bench import TaskBench, TaskNumbers
from harness.lockstep.settings import ScenarioBase
from harness.lockstep.task import Episode, TickHook
from harness.reaching.experimenter import ReachingExperimenter
from harness.reaching.metrics import EntryPointResult, ReachTracker
from harness.reaching.operator import Goal, ReachingOperator
from harness.recording import Mirror, Recorder
from harness.scene import PARKED_TIPS


@dataclass
class RunResult:
    scenario: str
    controller: str
    seed: int
    sim_time_s: float
    wall_time_s: float
    ticks: int
    entry_points: list[EntryPointResult]
    command_digest: str
    commands: int
    events: list[dict] = field(default_factory=list)
    recording: str | None = None
    profile: TickProfile | None = field(default=None, repr=False)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    @property
    def completed(self) -> bool:
        return all(e.trial_time_s is not None for e in self.entry_points)

    def to_json(self) -> dict:
        data = asdict(replace(self, profile=None))
        data.pop("profile")
        data["real_time_factor"] = self.real_time_factor
        data["completed"] = self.completed
        times = [e.trial_time_s for e in self.entry_points if e.trial_time_s is not None]
        data["mean_trial_time_s"] = float(np.mean(times)) if times else None
        return data


def _to_world(scenario: ScenarioBase, p_task) -> np.ndarray:
    return (scenario.scene.T_world_task @ np.append(np.asarray(p_task, dtype=float), 1.0))[:3]


def _keydot_facing_roll(scenario: ScenarioBase, q: np.ndarray) -> float:
    """The shaft roll that turns PSM1's keydot most squarely to the endoscope (the tip stays put)."""
    T_camera_psm1 = scenario.scene.T_camera_psm(1)

    def facing(roll: float) -> float:
        T = T_camera_psm1 @ keydot_in_psm1(np.array([q[0], q[1], q[2], roll, q[4], q[5]]))
        return -float(T[:3, 2] @ T[:3, 3]) / float(np.linalg.norm(T[:3, 3]))

    return max(np.linspace(-np.pi, np.pi, 73), key=facing)


def _start_joints(scenario: ScenarioBase, start_world: np.ndarray) -> dict[int, np.ndarray]:
    """Both arms with the wrist straight: PSM1's tip at the start, its keydot to the camera; PSM2 parked."""
    joints = {}
    for arm, tip in ((1, start_world), (2, PARKED_TIPS[2])):
        p_base = (np.linalg.inv(scenario.scene.T_world_psm(arm)) @ np.append(tip, 1.0))[:3]
        joints[arm] = aim_joints(p_base)
    joints[1][3] = _keydot_facing_roll(scenario, joints[1])
    return joints


def _entry_points_task(scenario: ScenarioBase) -> list[np.ndarray]:
    task = scenario.task
    start = np.asarray(task.start, dtype=float)
    direction = np.asarray(task.direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    points = []
    for d in task.distances:
        entry = start + d * direction
        entry[2] = task.surface_z
        points.append(entry)
    return points


def _goals(scenario: ScenarioBase) -> tuple[list[Goal], list[tuple[int, float]]]:
    """The operator's goals and, for each entry point, (goal index, distance from start)."""
    task = scenario.task
    start = np.asarray(task.start, dtype=float)
    goals, timed = [], []
    for j, (d, entry) in enumerate(zip(task.distances, _entry_points_task(scenario)), start=1):
        timed.append((len(goals), d))
        goals.append(Goal(_to_world(scenario, entry), task.insert_depth, label=f"entry {j}"))
        if task.return_to_start and j < len(task.distances):
            goals.append(Goal(_to_world(scenario, start), 0.0, label=f"return {j}"))
    return goals, timed


class ReachingRun:
    """The target-reaching `Task` (harness.lockstep.task): one operator hand on PSM1, the
    experimenter (C-IAC's surgeme source), the reach tracker. The display shows PSM1's true tip."""

    def __init__(self, scenario: ScenarioBase, seed: int, controller: str = "traditional") -> None:
        if controller not in ("traditional", "ciac"):
            raise ValueError(f"unknown controller {controller!r}: traditional or ciac")
        self.scenario, self.seed, self.controller = scenario, seed, controller
        self.start_world = _to_world(scenario, scenario.task.start)
        self.joints = _start_joints(scenario, self.start_world)
        self.goals, self.timed = _goals(scenario)
        self.tracker = ReachTracker(self.goals, scenario.task.tolerance)
        self.finish_tips: dict[int, np.ndarray] = {}
        self._tip = self.start_world
        self._position = np.zeros(3)
        R_world_hand = scenario.scene.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        self.operator = ReachingOperator(scenario.operator, R_world_hand, scenario.controller.scale, self.goals,
                                         hand_origin=np.zeros(3), R_world_view=scenario.scene.T_world_camera[:3, :3],
                                         seed=seed)
        self.experimenter = ReachingExperimenter(self.operator, {index for index, _ in self.timed})

    def start_joints(self) -> dict[int, np.ndarray]:
        return self.joints

    def bench(self) -> TaskBench:
        """C-IAC (with `controller` ciac) on the entry points at the scenario's heights, its
        surgeme from the experimenter's console."""
        scenario = self.scenario
        numbers = TaskNumbers(_entry_points_task(scenario), scenario.ciac.positioning_height,
                              scenario.ciac.handoff_height, len(scenario.task.distances))
        return TaskBench(numbers, ciac=self.controller == "ciac", surgemes=self.experimenter)

    def reset(self, rig: Rig) -> Sequence:
        self.rig = rig
        self.experimenter.assistance = rig.controller.assistance.get(1)  # the trial button presses it
        rotations = aligned_hands(rig, self.joints)
        self._rotation = rotations[1]
        self._idle_hand = hand_state(np.zeros(3), np.zeros(3), rotation=rotations[2])
        return ()

    @property
    def done(self) -> bool:
        return self.operator.done

    def describe(self) -> str:
        return f"{self.scenario.name}, {self.controller}, seed {self.seed}"

    def hands(self, now: float, seen: np.ndarray | None) -> dict[int, Sigma7State]:
        operator = self.operator
        index_before = operator.goal_index
        position, velocity = operator.update(now, seen)
        self.experimenter.watch(now)
        if operator.goal_index != index_before:
            self.finish_tips[index_before] = self._tip.copy()
        self._position = position
        return {1: hand_state(position, velocity, rotation=self._rotation), 2: self._idle_hand}

    def after_tick(self, now: float, tick: int, rig: Rig) -> np.ndarray:
        self._tip = rig.tip_position(1)
        if not self.operator.done:
            self.tracker.update(now, self.operator.goal_index, self._tip)
        return self._tip

    def record(self, now: float, tick: int, recorder: Recorder, channels: RunChannels) -> None:
        rig = self.rig
        record_arms(recorder, rig, now)
        latest = rig.clients[1].latest
        if latest is not None:
            recorder.message("/master_right/state", now, {"position": latest.position, "sequence": latest.sequence})
        recorder.message("/operator/hand", now, {"position": self._position, "goal": self.operator.goal_index})
        camera = rig.controller.camera
        if camera is not None and camera.latest is not None:
            seen = camera.latest
            recorder.message("/vision/psm1", now, {"capture_time": seen.timestamp, "sequence": seen.sequence,
                                                   "board_seen": seen.board_seen, "keydot_seen": seen.keydot_seen})
        record_ciac(recorder, now, rig.controller.assistance.get(1))
        channels.tick(now)

    def result(self, episode: Episode) -> RunResult:
        results = [self.tracker.result(i, self.operator.progress[i], d, self.finish_tips.get(i))
                   for i, d in self.timed]
        return RunResult(
            scenario=self.scenario.name, controller=self.controller, seed=self.seed, sim_time_s=episode.sim_time_s,
            wall_time_s=episode.wall_time_s, ticks=episode.ticks, entry_points=results,
            command_digest=episode.command_digest, commands=episode.commands, events=episode.events,
            recording=episode.recording, profile=episode.profile,
        )


def run_scenario(
    scenario: ScenarioBase, seed: int, out_dir: Path | None = None, controller: str = "traditional",
    profile: bool = False, hooks: Sequence[TickHook] = (), record_images: float = 10.0, live: Mirror | None = None,
) -> RunResult:
    """Run the target-reaching task to completion or to the scenario's time limit
    (`harness.lockstep.episode.run_episode`, where the arguments are described)."""
    return run_episode(scenario, ReachingRun(scenario, seed, controller), seed, hooks=hooks, out_dir=out_dir,
                       record_images=record_images, live=live, profile=profile)
