"""The lock-step four-throw suture: both hands, both arms, the needle, C-IAC, the metrics.

Each 1 ms tick the operator's two hands publish through the delayed sigma.7 links, both
PSMs servo in pybullet, the endoscope renders when a frame is due, and the production
controller acts (traditional teleoperation, or C-IAC on PSM1 with its surgeme from the
online classifier when a model is given, else from the operator's ground truth). Every
10 ms the ground truth (tool poses, jaws) moves the needle and reaches the display that
the operator sees a display-delay later; every 50 ms (20 Hz) a row of the 76 JIGSAWS
kinematic columns and the timeline are kept. Only the real-time figure reads a clock.
"""
from __future__ import annotations

import time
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
from harness.emulators.camera_link import LockstepCamera
from harness.emulators.latency import DelayLine, LinkImpairment
from harness.operators.skill import SutureSkill, skill_level
from harness.operators.suture import SutureOperator, View
from harness.foxglove_channels import RunChannels
from harness.recording import RECORDING, Mirror, Recorder
from harness.rig import ARMS, Rig, aim_joints, build_rig
from harness.runner import EventLog, TickHook, aligned_hands, record_arms, record_ciac, run_events
from harness.scenarios import Scenario
from harness.suture.assist import GroundTruthSurgemes, load_recogniser, suture_ciac
from harness.suture.metrics import online_accuracy, perpendicularity_deg, stats, surgeme_times, throw_times
from harness.suture.needle import Needle
from harness.suture.needle_view import NeedleView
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

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def to_json(self) -> dict:
        """Every metric, without the 20 Hz arrays."""
        skip = {"timeline", "kinematics_20hz", "labels_20hz"}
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


def run_suture(scenario: Scenario, seed: int, controller: str = "traditional", skill: str | SutureSkill = "expert",
               out_dir: Path | None = None, model: Path | None = None, throws: int | None = None,
               hooks: Sequence[TickHook] = (), record_images: float = 10.0, live: Mirror | None = None) -> SutureResult:
    """Run the suture to completion or to the scenario's time limit; see the module docstring.

    `skill` names a preset level (or is a `SutureSkill`, reported as "custom"); `model` is a
    recogniser file (C-IAC then follows the online classifier, and its accuracy is measured
    for either controller); `throws` runs only the first N throws; with `out_dir` an MCAP
    recording `run.mcap` is written there, its `/events` as they happen (the report itself:
    `harness.suture.report`); `hooks` act around every tick, as in `harness.runner.run_scenario`
    (fault injection); `record_images` and `live` as there."""
    task = scenario.task
    if not isinstance(task, SutureTask):
        raise ValueError(f"scenario {scenario.name!r} is not a suture (task.kind {task.kind!r})")
    if controller not in ("traditional", "ciac"):
        raise ValueError(f"unknown controller {controller!r}: traditional or ciac")
    n_throws = task.throws_to_run(throws)
    level = skill if isinstance(skill, SutureSkill) else skill_level(skill)
    skill_name = "custom" if isinstance(skill, SutureSkill) else skill
    world = SutureWorld(task, scenario.scene)
    scene = scenario.scene
    joints = start_joints(world, scene, task)
    rig = build_rig(scenario, seed, joints)
    recorder = Recorder(out_dir / RECORDING, live=live) if out_dir is not None else None
    log = EventLog(rig, recorder) if recorder is not None else None
    wall_start = time.perf_counter()
    try:
        channels = (RunChannels(recorder, scene, rig, scenario.endoscope.camera, record_images)
                    if recorder is not None else None)
        R_world_hand = scene.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        operator = SutureOperator(level, world, R_world_hand, scene.T_world_camera[:3, :3], scenario.controller.scale,
                                  n_throws, seed, aligned_hands(rig, joints), assisted=controller == "ciac")
        recogniser = load_recogniser(model) if model is not None else None
        rig.controller.recogniser = recogniser
        source = recogniser if recogniser is not None else GroundTruthSurgemes(operator)
        assist = None
        if controller == "ciac":
            assist = rig.controller.assistance[1] = suture_ciac(scenario, world, rig, source)
        needle = Needle(world.needle, world.T_task_world, world.throws[0].entry, task.grasp_distance)
        needle.T_world_needle = rig.T_world_tip(needle.holder)  # in the CHENA for the frames before its first update
        camera = (LockstepCamera(scenario, rig, seed, recorder, occluders=[NeedleView(needle)], channels=channels)
                  if scenario.endoscope.enabled else None)
        display: DelayLine[View] = DelayLine(LinkImpairment(delay=scenario.links.display_delay), seed=seed)
        T_psm_world = {arm: np.linalg.inv(scene.T_world_psm(arm)) for arm in ARMS}
        motion = {arm: ToolMotion() for arm in ARMS}
        perp: list[float] = []
        times, truth, predicted, lambdas, rows = [], [], [], [], []
        record_every = max(1, round(1.0 / (scenario.record_rate * scenario.period)))
        view: View | None = None
        throw_seen = 1
        ticks = 0
        if log is not None:
            log.mark(rig.clock.now(), "run_start", f"{scenario.name}, {controller}, {skill_name} operator, seed {seed}")
            channels.start(rig.clock.now())
        while not operator.done and rig.clock.now() < scenario.time_limit:
            now = rig.clock.advance(scenario.period)
            ticks += 1
            for seen in display.pop_due(now):
                view = seen
            if operator.throw != throw_seen:
                throw_seen = operator.throw
                needle.new_throw(world.throws[throw_seen - 1].entry)
            hands = operator.update(now, view)
            if camera is not None:
                camera.step(now)
            for hook in hooks:
                hook.before_tick(now, rig, hands)
            rig.tick(now, scenario.period, hands)
            for hook in hooks:
                hook.after_tick(now, rig)
            if recorder is not None:
                for arm, link in rig.controller.links.items():
                    if link.command is not None:
                        recorder.command(arm, link.command.q, link.command.jaw)
                log.after_tick()
            if ticks % STATE_EVERY:
                continue
            T_tool = {arm: rig.T_world_tip(arm) for arm in ARMS}
            jaws = {arm: float(rig.emulated_psms[arm].true_joint_positions()[6]) for arm in ARMS}
            needle.update(now, T_tool, jaws)
            display.push(now, View(now, T_tool, jaws, needle.holder, needle.tip_world(), needle.grasp_world(),
                                   needle.inserted, needle.emerged, needle.extracted))
            if operator.surgeme == Surgeme.PUSH:
                perp.append(perpendicularity_deg(world.T_task_world[:3, :3] @ T_tool[1][:3, :3]))
            if ticks % ROW_EVERY == 0:
                record = assist.record() if assist is not None else {}
                guess = recogniser.current(now) if recogniser is not None else None
                times.append(now)
                truth.append(int(operator.surgeme))
                predicted.append(-1 if guess is None else int(guess))
                lambdas.append(float(record.get("lambda", 0.0)))
                rows.append(_row(hands, {a: T_psm_world[a] @ T_tool[a] for a in ARMS}, motion, now, jaws))
            if recorder is not None and ticks % record_every == 0:
                _record(recorder, rig, now, T_tool, needle, operator, assist, recogniser)
                channels.tick(now)
                channels.needle(now, needle.body_task())
        end = rig.clock.now()
        events = run_events(rig)
        if log is not None:
            log.mark(end, "run_end", "operator finished" if operator.done else "time limit")
    finally:
        if recorder is not None:
            recorder.close()
        rig.close()
    wall = time.perf_counter() - wall_start
    completed_throws = operator.throw if operator.done else operator.throw - 1
    timeline = {"time": np.array(times), "truth": np.array(truth, dtype=int),
                "predicted": np.array(predicted, dtype=int), "lambda": np.array(lambdas)}
    return SutureResult(
        scenario=scenario.name, controller=controller, skill=skill_name, seed=seed, completed=operator.done,
        throws_completed=completed_throws, total_time_s=end if operator.done else None,
        throw_times_s=throw_times(operator.transitions, end, completed_throws),
        surgeme_times_s=surgeme_times(operator.transitions, end),
        push_perpendicularity_deg=stats(perp),
        online_accuracy=online_accuracy(timeline["truth"], timeline["predicted"]) if recogniser is not None else None,
        lambda_stats=stats(lambdas, ("mean", "std", "min", "max")) if assist is not None else stats([], ("mean", "std", "min", "max")),
        sim_time_s=end, wall_time_s=wall, surgeme_source="ground_truth" if recogniser is None else f"model:{model}",
        timeline=timeline, kinematics_20hz=np.array(rows).reshape(-1, KINEMATIC_COLUMNS),
        labels_20hz=timeline["truth"].copy(),
        needle_events=[{"time": e.time, "kind": e.kind, **e.detail} for e in needle.events],
        controller_events=events,
        command_digest=recorder.command_digest if recorder is not None else "",
        recording=str(out_dir / RECORDING) if out_dir is not None else None,
    )


def _record(recorder: Recorder, rig: Rig, now: float, T_tool: dict, needle: Needle, operator: SutureOperator,
            assist, recogniser) -> None:
    record_arms(recorder, rig, now)
    recorder.message("/needle", now, {"holder": needle.holder, "tip": needle.tip_world(), "emerged": needle.emerged,
                                      "extracted": needle.extracted})
    recorder.message("/operator/surgeme", now, {"surgeme": int(operator.surgeme), "throw": operator.throw})
    recorder.message("/surgeme", now, _surgeme(now, operator, recogniser))
    record_ciac(recorder, now, assist)


def _surgeme(now: float, operator: SutureOperator, recogniser) -> dict:
    """The ground-truth surgeme, the classifier's emitted one and its network's last class probabilities."""
    guess = recogniser.current(now) if recogniser is not None else None
    p = recogniser.last_probabilities if recogniser is not None else None
    return {"truth": int(operator.surgeme), "truth_label": operator.surgeme.label,
            "predicted": None if guess is None else int(guess), "predicted_label": None if guess is None else guess.label,
            "probabilities": {s.label: (float(p[int(s)]) if p is not None else 0.0) for s in Surgeme},
            "throw": operator.throw}
