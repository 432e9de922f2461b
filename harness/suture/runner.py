"""The lock-step four-throw suture: both hands, both arms, the needle, C-IAC, the metrics.

`SutureRun` is the suture's `Task` for `harness.lockstep.episode.run_episode`; `run_suture`
runs it. Each 1 ms tick the operator's two hands publish through the delayed sigma.7 links, both
PSMs servo in pybullet, the endoscope renders when a frame is due, and the production
controller acts (traditional teleoperation, or C-IAC on PSM1 with its surgeme from the
online classifier when a model is given, else from the operator's ground truth). Every
10 ms the ground truth (tool poses, jaws) moves the needle and reaches the display that
the operator sees a display-delay later; every 50 ms (20 Hz) a row of the 76 JIGSAWS
kinematic columns and the timeline are kept. Only the real-time figure reads a clock.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from controller import kinematics
from controller.recognition.features import KINEMATIC_COLUMNS
from controller.surgeme import Surgeme
from controller.teleop import R_CAMERA_MASTER
from controller.tool_motion import ToolMotion
from firmware_io.sigma7 import Sigma7State
from harness.foxglove_channels import RunChannels
from harness.lockstep.episode import run_episode
from harness.lockstep.records import record_arms, record_ciac
from harness.lockstep.rig import ARMS, Rig, TickProfile, aim_joints, aligned_hands
from harness.lockstep.scenario_bench import TaskBench
from harness.lockstep.settings import ScenarioBase
from harness.lockstep.task import Episode, TickHook
from harness.recording import Mirror, Recorder
from harness.suture.assist import GroundTruthSurgemes, suture_numbers
from harness.suture.metrics import online_accuracy, perpendicularity_deg, stats, surgeme_times, throw_times
from harness.suture.needle import Needle
from harness.suture.needle_view import NeedleView
from harness.suture.operator import SutureOperator, View
from harness.suture.skill import SutureSkill, skill_level
from harness.suture.task import SutureTask
from harness.suture.world import SutureWorld

STATE_EVERY = 10  # ticks between ground-truth samples (100 Hz)
ROW_EVERY = 50  # ticks between 20 Hz rows


@dataclass
class SutureResult:
    scenario: str
    controller: str
    skill: str
    seed: int
    completed: bool
    throws_completed: int
    total_time_s: float | None  # None when the run did not complete
    throw_times_s: list[float]
    surgeme_times_s: dict[str, float]
    push_perpendicularity_deg: dict[str, float | None]
    online_accuracy: float | None
    lambda_stats: dict[str, float | None]
    sim_time_s: float
    wall_time_s: float
    surgeme_source: str
    timeline: dict[str, np.ndarray] = field(repr=False)
    kinematics_20hz: np.ndarray = field(repr=False)
    labels_20hz: np.ndarray = field(repr=False)
    needle_events: list[dict] = field(default_factory=list)
    controller_events: list[dict] = field(default_factory=list)
    command_digest: str = ""
    recording: str | None = None
    profile: TickProfile | None = field(default=None, repr=False)  # with `profile`: ciac-harness bench

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def to_json(self) -> dict:
        """Every metric, without the 20 Hz arrays."""
        skip = {"timeline", "kinematics_20hz", "labels_20hz", "profile"}
        data = {k: v for k, v in self.__dict__.items() if k not in skip}
        data["real_time_factor"] = self.real_time_factor
        data["mean_throw_time_s"] = float(np.mean(self.throw_times_s)) if self.throw_times_s else None
        data["samples_20hz"] = int(len(self.labels_20hz))
        return data


def start_joints(world: SutureWorld, scene, task: SutureTask) -> dict[int, np.ndarray]:
    """PSM1 with the needle near the first throw, turned `start_rotvec_deg` off the insertion pose; PSM2 straight."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(task.start_rotvec_deg)).as_matrix() @ world.throws[0].R_insert
    T[:3, 3] = task.start
    T_base = np.linalg.inv(scene.T_world_psm(1)) @ world.T_world_task @ T
    q1 = kinematics.inverse(T_base, q_seed=aim_joints(T_base[:3, 3]))
    p2 = (np.linalg.inv(scene.T_world_psm(2)) @ np.append(world.to_world(task.psm2_start), 1.0))[:3]
    return {1: q1, 2: aim_joints(p2)}


def _row(hands: dict, T_base_tool: dict[int, np.ndarray], motion: dict[int, ToolMotion], now: float,
         jaws: dict[int, float]) -> np.ndarray:
    """One 76-column row: master left, master right, PSM left (2), PSM right (1)."""
    parts = []
    for arm in (2, 1):
        h = hands[arm]
        parts += [h.position, h.rotation.ravel(), h.linear_velocity, h.angular_velocity, [h.gripper_angle]]
    for arm in (2, 1):
        m = motion[arm].sample(now, T_base_tool[arm], jaws[arm])
        T = T_base_tool[arm]
        parts += [T[:3, 3], T[:3, :3].ravel(), m.linear_velocity, m.angular_velocity, [m.gripper_angle]]
    row = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
    assert row.shape == (KINEMATIC_COLUMNS,)
    return row


class SutureRun:
    """The suture's `Task` (harness.lockstep.task): both hands, the needle, the metrics.
    The display shows a `View` of the ground truth every `STATE_EVERY` ticks."""

    def __init__(self, scenario: ScenarioBase, seed: int, controller: str = "traditional",
                 skill: str | SutureSkill = "expert", model: Path | None = None, throws: int | None = None) -> None:
        task = scenario.task
        if not isinstance(task, SutureTask):
            raise ValueError(f"scenario {scenario.name!r} is not a suture (task.kind {task.kind!r})")
        if controller not in ("traditional", "ciac"):
            raise ValueError(f"unknown controller {controller!r}: traditional or ciac")
        self.scenario, self.seed, self.controller, self.model = scenario, seed, controller, model
        self.n_throws = task.throws_to_run(throws)
        self.level = skill if isinstance(skill, SutureSkill) else skill_level(skill)
        self.skill_name = "custom" if isinstance(skill, SutureSkill) else skill
        self.world = SutureWorld(task, scenario.scene)
        self.joints = start_joints(self.world, scenario.scene, task)
        self.T_psm_world = {arm: np.linalg.inv(scenario.scene.T_world_psm(arm)) for arm in ARMS}
        self.motion = {arm: ToolMotion() for arm in ARMS}
        self.perp: list[float] = []
        self.times: list[float] = []
        self.truth: list[int] = []
        self.predicted: list[int] = []
        self.lambdas: list[float] = []
        self.rows: list[np.ndarray] = []
        self._throw_seen = 1
        self._truth = GroundTruthSurgemes()

    def start_joints(self) -> dict[int, np.ndarray]:
        return self.joints

    def bench(self) -> TaskBench:
        """C-IAC (with `controller` ciac) on the throws and the needle's heights; the recogniser
        with a model (C-IAC follows it), else C-IAC follows the operator's ground truth."""
        return TaskBench(suture_numbers(self.world, self.n_throws), ciac=self.controller == "ciac", model=self.model,
                         surgemes=self._truth if self.model is None else None)

    def reset(self, rig: Rig) -> Sequence:
        scenario, world = self.scenario, self.world
        scene = scenario.scene
        self.rig = rig
        R_world_hand = scene.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        self.operator = self._truth.operator = SutureOperator(
            self.level, world, R_world_hand, scene.T_world_camera[:3, :3], scenario.controller.scale, self.n_throws,
            self.seed, aligned_hands(rig, self.joints), assisted=self.controller == "ciac")
        self.recogniser = rig.controller.recogniser
        self.assist = rig.controller.assistance.get(1)
        self.needle = Needle(world.needle, world.T_task_world, world.throws[0].entry, scenario.task.grasp_distance)
        self.needle.T_world_needle = rig.T_world_tip(self.needle.holder)  # in the CHENA for the frames before its first update
        return [NeedleView(self.needle)]

    @property
    def done(self) -> bool:
        return self.operator.done

    def describe(self) -> str:
        return f"{self.scenario.name}, {self.controller}, {self.skill_name} operator, seed {self.seed}"

    def hands(self, now: float, seen: View | None) -> dict[int, Sigma7State]:
        operator = self.operator
        if operator.throw != self._throw_seen:
            self._throw_seen = operator.throw
            self.needle.new_throw(self.world.throws[self._throw_seen - 1].entry)
        self._hands = operator.update(now, seen)
        return self._hands

    def after_tick(self, now: float, tick: int, rig: Rig) -> View | None:
        """Every `STATE_EVERY` ticks: the needle follows the ground truth, the display gets a
        `View`, Push's perpendicularity is sampled, and every `ROW_EVERY` a 20 Hz row is kept."""
        if tick % STATE_EVERY:
            return None
        needle, operator = self.needle, self.operator
        T_tool = self._T_tool = {arm: rig.T_world_tip(arm) for arm in ARMS}
        jaws = {arm: float(rig.emulated_psms[arm].true_joint_positions()[6]) for arm in ARMS}
        needle.update(now, T_tool, jaws)
        view = View(now, T_tool, jaws, needle.holder, needle.tip_world(), needle.grasp_world(),
                    needle.inserted, needle.emerged, needle.extracted)
        if operator.surgeme == Surgeme.PUSH:
            self.perp.append(perpendicularity_deg(self.world.T_task_world[:3, :3] @ T_tool[1][:3, :3]))
        if tick % ROW_EVERY == 0:
            record = self.assist.record() if self.assist is not None else {}
            guess = self.recogniser.current(now) if self.recogniser is not None else None
            self.times.append(now)
            self.truth.append(int(operator.surgeme))
            self.predicted.append(-1 if guess is None else int(guess))
            self.lambdas.append(float(record.get("lambda", 0.0)))
            self.rows.append(_row(self._hands, {a: self.T_psm_world[a] @ T_tool[a] for a in ARMS}, self.motion, now,
                                  jaws))
        return view

    def record(self, now: float, tick: int, recorder: Recorder, channels: RunChannels) -> None:
        """On the ticks that also sampled the ground truth (`after_tick`), as the needle moves with it."""
        if tick % STATE_EVERY:
            return
        needle, operator = self.needle, self.operator
        record_arms(recorder, self.rig, now)
        recorder.message("/needle", now, {"holder": needle.holder, "tip": needle.tip_world(),
                                          "emerged": needle.emerged, "extracted": needle.extracted})
        recorder.message("/operator/surgeme", now, {"surgeme": int(operator.surgeme), "throw": operator.throw})
        recorder.message("/surgeme", now, _surgeme(now, operator, self.recogniser))
        record_ciac(recorder, now, self.assist)
        channels.tick(now)
        channels.needle(now, needle.body_task())

    def result(self, episode: Episode) -> SutureResult:
        operator, end = self.operator, episode.sim_time_s
        completed_throws = operator.throw if operator.done else operator.throw - 1
        timeline = {"time": np.array(self.times), "truth": np.array(self.truth, dtype=int),
                    "predicted": np.array(self.predicted, dtype=int), "lambda": np.array(self.lambdas)}
        lambda_keys = ("mean", "std", "min", "max")
        return SutureResult(
            scenario=self.scenario.name, controller=self.controller, skill=self.skill_name, seed=self.seed,
            completed=operator.done, throws_completed=completed_throws, total_time_s=end if operator.done else None,
            throw_times_s=throw_times(operator.transitions, end, completed_throws),
            surgeme_times_s=surgeme_times(operator.transitions, end),
            push_perpendicularity_deg=stats(self.perp),
            online_accuracy=(online_accuracy(timeline["truth"], timeline["predicted"])
                             if self.recogniser is not None else None),
            lambda_stats=stats(self.lambdas, lambda_keys) if self.assist is not None else stats([], lambda_keys),
            sim_time_s=end, wall_time_s=episode.wall_time_s,
            surgeme_source="ground_truth" if self.recogniser is None else f"model:{self.model}",
            timeline=timeline, kinematics_20hz=np.array(self.rows).reshape(-1, KINEMATIC_COLUMNS),
            labels_20hz=timeline["truth"].copy(),
            needle_events=[{"time": e.time, "kind": e.kind, **e.detail} for e in self.needle.events],
            controller_events=episode.events, command_digest=episode.command_digest, recording=episode.recording,
            profile=episode.profile,
        )


def run_suture(scenario: ScenarioBase, seed: int, controller: str = "traditional",
               skill: str | SutureSkill = "expert", out_dir: Path | None = None, model: Path | None = None,
               throws: int | None = None, hooks: Sequence[TickHook] = (), record_images: float = 10.0,
               live: Mirror | None = None, camera_process: bool = True, profile: bool = False) -> SutureResult:
    """Run the suture to completion or to the scenario's time limit; see the module docstring.

    `skill` names a preset level (or is a `SutureSkill`, reported as "custom"); `model` is a
    recogniser file (C-IAC then follows the online classifier, and its accuracy is measured
    for either controller); `throws` runs only the first N throws; the rest (`camera_process`, `profile`) as in
    `harness.lockstep.episode.run_episode` (the report itself: `harness.suture.report`)."""
    task = SutureRun(scenario, seed, controller, skill, model, throws)
    return run_episode(scenario, task, seed, hooks=hooks, out_dir=out_dir, record_images=record_images, live=live,
                       camera_process=camera_process, profile=profile)


def _surgeme(now: float, operator: SutureOperator, recogniser) -> dict:
    """The ground-truth surgeme, the classifier's emitted one and its network's last class probabilities."""
    guess = recogniser.current(now) if recogniser is not None else None
    p = recogniser.last_probabilities if recogniser is not None else None
    return {"truth": int(operator.surgeme), "truth_label": operator.surgeme.label,
            "predicted": None if guess is None else int(guess), "predicted_label": None if guess is None else guess.label,
            "probabilities": {s.label: (float(p[int(s)]) if p is not None else 0.0) for s in Surgeme},
            "throw": operator.throw}
