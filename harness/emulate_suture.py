"""The paper's four-throw suture as wall-clock services: what `emulate --scenario` serves.

`WallClockSuture` wraps an `EmulatedDvrk` (both PSMs behind socketcand, both sigma.7
masters streaming) with the suture world of the lock-step run (`harness.suture.runner`):
the phantom, the needle and its throws, and the simulated `SutureOperator` driving both
masters from what it sees. Each millisecond of the monotonic clock, on the stepping
thread (pybullet's): the arms servo and step; the operator, on the scenario's clock,
acts on the newest `View` its display has shown; every 10 ms the ground truth (tool
poses, jaws) moves the needle and enters the display, which shows it a display-delay
later; when an endoscope frame is due a `Snapshot` goes to the camera's own
process (`harness.emulate_camera`). The masters stream the operator's newest states.

The scenario's clock starts when the operator can start: both masters connected and both
PSMs enabled by a controller for `SETTLE` s (its supervisor then holds the arms while it
aligns). Before that the hands hold still and the scene is shown as at time 0. The
occlusion schedule and feed faults of the scenario are timed on this clock, and so is
the ground-truth surgeme timeline (`timeline()`), which also gives the start on the
host's monotonic and Unix clocks, so that another process can line its own times up.
The MJPEG server (in the camera's process) also answers `POST /occlusion` (full | off): the
whole view covered until switched off (`EndoscopeStream.occlude`), for the two-process
dry-run test.
When the operator has finished, the hands hold still `LINGER` s more and `done` is set.
This module reads the wall clock (to stamp the start), as `harness.emulate` does.
"""
from __future__ import annotations

import functools
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path


from controller.bench import PAIRS, BenchConfig, TeleopSettings
from controller.teleop import R_CAMERA_MASTER
from firmware_io.clock import Clock
from firmware_io.sigma7 import Sigma7State
from harness.atomic import write_atomic
from harness.emulate import EmulatedDvrk, EmulatePorts, aligned_rotations
from harness.emulate_camera import CameraProcess, Snapshot
from harness.lockstep.camera_link import endoscope_model
from harness.emulators.endoscope import ScenePoses
from harness.emulators.latency import DelayLine, LinkImpairment
from harness.live import LiveView
from harness.suture.skill import skill_level
from harness.suture.operator import SutureOperator, View
from harness.scenarios import Scenario
from harness.suture.needle import Needle
from harness.suture.runner import STATE_EVERY, start_joints
from harness.suture.world import SutureWorld

#: s both arms are enabled and both masters connected before the operator starts
SETTLE = 0.5
#: s the hands hold still after the last hand-off, before `done`
LINGER = 2.0


class WallClockSuture:
    """The suture world, its operator and the endoscope, at wall-clock rate on loopback."""

    def __init__(self, scenario: Scenario, skill: str, seed: int = 1, ports: EmulatePorts = EmulatePorts(),
                 assisted: bool = True, note: Callable[[str], None] = lambda text: None,
                 live: LiveView | None = None, clock: Clock | None = None) -> None:
        """`clock` is the services' (monotonic by default); `assisted` is an operator trained on C-IAC."""
        task, scene = scenario.task, scenario.scene
        self.scenario, self.skill, self.seed, self.note = scenario, skill, seed, note
        self.world = SutureWorld(task, scene)
        joints = start_joints(self.world, scene, task)
        R_world_hand = scene.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        self.operator = SutureOperator(skill_level(skill), self.world, R_world_hand, scene.T_world_camera[:3, :3],
                                       scenario.controller.scale, task.throws_to_run(None), seed,
                                       aligned_rotations(scene, joints), assisted=assisted,
                                       realigns=True)
        self._states: dict[int, Sigma7State] = self.operator.update(0.0, None)
        hands = {side: functools.partial(self._state, arm) for arm, (side, _) in PAIRS.items()}
        self.dvrk = EmulatedDvrk(ports, seed=seed, scene=scene, clock=clock, note=note, live=live, joints=joints,
                                 hands=hands, master_link=scenario.links.sigma7)
        self.clock = self.dvrk.clock
        self.needle = Needle(self.world.needle, self.world.T_task_world, self.world.throws[0].entry,
                             task.grasp_distance)
        self.needle.T_world_needle = self.dvrk.psms[1].tool_pose_world()
        self.display: DelayLine[View] = DelayLine(LinkImpairment(delay=scenario.links.display_delay), seed=seed)
        self.camera_model = endoscope_model(scenario.endoscope)
        self.camera = CameraProcess(scenario, seed, ports.camera)
        self._frame_period = 1.0 / scenario.endoscope.camera.rate_hz
        self._view: View | None = None
        self._throw = 1
        self._ticks = 0
        self._ready_since: float | None = None
        self._origin: float | None = None  # the scenario's time 0 on the emulator's clock
        self._finished_at: float | None = None
        self._next_frame = 0.0
        self._transitions_seen = len(self.operator.transitions)
        self.started_monotonic: float | None = None
        self.started_unix: float | None = None
        self.transitions_changed = threading.Event()
        self.done = threading.Event()

    def _state(self, arm: int, now: float) -> Sigma7State:
        """What master `arm` streams (from `EmulatedDvrk.step`): the operator's newest state."""
        return self._states[arm]

    def start(self) -> BenchConfig:
        """Listen everywhere (the MJPEG stream too) and start streaming; the devices' bench,
        with the scenario's teleoperation settings. OSError (a port in use) after closing what had started."""
        bench = self.dvrk.start()
        try:
            self.camera.start()
        except OSError:
            self.dvrk.close()
            raise
        settings = self.scenario.controller
        masters = {side: master.model_copy(update={"watchdog": settings.watchdog})
                   for side, master in bench.masters.items()}
        return bench.model_copy(update={
            "name": self.scenario.name, "masters": masters,
            "teleop": TeleopSettings(scale=settings.scale, heartbeat_timeout=settings.heartbeat_timeout)})

    @property
    def started(self) -> bool:
        return self._origin is not None

    def step(self, now: float) -> None:
        """One millisecond: the operator acts, the arms servo and step, the display and camera see."""
        t = self._scenario_time(now)
        if t is not None:
            for seen in self.display.pop_due(t):
                self._view = seen
            operator = self.operator
            if operator.throw != self._throw:
                self._throw = operator.throw
                self.needle.new_throw(self.world.throws[self._throw - 1].entry)
            self._states = operator.update(t, self._view)
            if len(operator.transitions) != self._transitions_seen:
                self._transitions_seen = len(operator.transitions)
                self.transitions_changed.set()
                self.note(f"{now:8.3f} s  operator: throw {operator.throw} {operator.surgeme.label} at {t:.2f} s")
            if operator.done and self._finished_at is None:
                self._finished_at = now
                self.transitions_changed.set()
                self.note(f"{now:8.3f} s  the operator has finished {operator.throw} throws in {t:.1f} s")
        self.dvrk.step(now)
        self._ticks += 1
        if self._ticks % STATE_EVERY == 0:
            self._see(0.0 if t is None else t)
        if now >= self._next_frame:
            self._next_frame = max(self._next_frame + self._frame_period, now)
            self.camera.offer(Snapshot(0.0 if t is None else t, self._poses(), self.needle.body_task()))
        if self._finished_at is not None and now - self._finished_at >= LINGER:
            self.done.set()

    def _scenario_time(self, now: float) -> float | None:
        """The scenario's time at `now`; None until the operator can start (and starts it then)."""
        if self._origin is not None:
            return now - self._origin
        ready = (all(psm.state == "ENABLED" for psm in self.dvrk.psms.values())
                 and all(master.server.client_connected for master in self.dvrk.masters.values()))
        self._ready_since = (self._ready_since if self._ready_since is not None else now) if ready else None
        if ready and now - self._ready_since >= SETTLE:
            self._origin = now
            self.started_monotonic, self.started_unix = time.monotonic(), time.time()
            self.transitions_changed.set()
            self.note(f"{now:8.3f} s  both arms enabled: the {self.skill} operator starts the suture")
            return 0.0
        return None

    def _see(self, t: float) -> None:
        """The ground truth moves the needle and enters the operator's display."""
        psms, needle = self.dvrk.psms, self.needle
        T_tool = {arm: psm.tool_pose_world() for arm, psm in psms.items()}
        jaws = {arm: float(psm.true_joint_positions()[6]) for arm, psm in psms.items()}
        needle.update(t, T_tool, jaws)
        if self._origin is not None:
            self.display.push(t, View(t, T_tool, jaws, needle.holder, needle.tip_world(), needle.grasp_world(),
                                      needle.inserted, needle.emerged, needle.extracted))

    def _poses(self) -> ScenePoses:
        psms = self.dvrk.psms
        return ScenePoses.of_tools(self.scenario.scene, psms[1].tool_pose_world(), psms[2].tool_pose_world())

    def timeline(self) -> dict:
        """The operator's ground-truth surgemes: each change (scenario time, surgeme, throw),
        the start on the host's clocks, and whether and when the operator finished."""
        operator = self.operator
        end = None if self._finished_at is None else self._finished_at - self._origin
        return {
            "scenario": self.scenario.name, "skill": self.skill, "seed": self.seed,
            "time": "s since the operator started; started_monotonic is that instant on the host's "
                    "CLOCK_MONOTONIC (Python's time.monotonic), started_unix on its Unix clock",
            "started_monotonic": self.started_monotonic, "started_unix": self.started_unix,
            "finished": operator.done, "end": end,
            "throws_completed": operator.throw if operator.done else operator.throw - 1,
            "transitions": [{"time": float(time_), "surgeme": surgeme.label, "surgeme_id": int(surgeme), "throw": throw}
                            for time_, throw, surgeme in list(operator.transitions)] if self.started else [],
        }

    def close(self) -> None:
        self.camera.close()
        self.dvrk.close()


class TimelineFile:
    """Keeps `path` holding the suture's timeline (JSON), rewritten atomically after every
    change, from its own thread (a write and its fsync never stall the 1 kHz step)."""

    def __init__(self, suture: WallClockSuture, path: Path) -> None:
        self.suture, self.path = suture, path
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="timeline", daemon=True)

    def start(self) -> None:
        self.write()
        self._thread.start()

    def write(self) -> None:
        write_atomic(self.path, (json.dumps(self.suture.timeline(), indent=1) + "\n").encode())

    def _run(self) -> None:
        changed = self.suture.transitions_changed
        while not self._stop.is_set():
            if changed.wait(0.2):
                changed.clear()
                self.write()

    def close(self) -> None:
        """Stop rewriting, and write the final timeline."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.write()
