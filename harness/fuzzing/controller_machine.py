"""A hypothesis state machine over the whole production controller, judged on the bus.

Each example builds a real `Controller` on real links (`ControllerBed`: a TCP master
writing raw bytes, a python-can virtual bus to a scripted PSM), optionally with C-IAC
attached, and drives it with rules: hand motion and jumps, rotations and alignment,
non-finite fields, bent rotations, undefined buttons, garbage bytes and frames split
across reads, clutch, presence, a silent master, camera results and surgemes, missing
heartbeats, heartbeats reporting BOOT, DISABLED or FAULT, FAULT frames, CAN error
frames, a lost joint feedback, a joint pushed off its setpoint, the operator's reset,
and clock steps up to seconds (a stalled loop).

Every tick's SETPOINT frames, as they really went on the bus, are judged by
`harness.fuzzing.setpoint_judge.SetpointJudge` (its docstring lists the invariants).
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    precondition,
    rule,
    run_state_machine_as_test,
)
from scipy.spatial.transform import Rotation

from controller import kinematics
from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence
from controller.safety import SupervisorState
from controller.surgeme import Surgeme
from firmware_io.sigma7_frames import Buttons
from harness.fuzzing.budget import budget
from harness.fuzzing.controller_bed import ARM, ControllerBed
from harness.fuzzing.setpoint_judge import PERIOD, ControllerFuzzReport, SetpointJudge
from harness.rig import aim_joints
from harness.scene import Scene

SCENE = Scene()
TASK = CiacConfig(
    entry_points=tuple((0.01 * k, 0.0, 0.0) for k in range(1, 5)),
    workspace_lo=(-0.03, -0.04, -0.005), workspace_hi=(0.07, 0.04, 0.05),
    positioning_height=0.004, handoff_height=0.015, pull_height=0.02, intent_backend="scalar",
)
#: ticks of a missing heartbeat or joint state: short ones, and ones around the 100 ms timeouts
LONG_GAP = st.one_of(st.integers(1, 20), st.integers(95, 115))


class Surgemes:
    """The surgeme source C-IAC reads: whatever the last rule set."""

    def __init__(self) -> None:
        self.value: Surgeme | None = None

    def current(self, now: float) -> Surgeme | None:
        return self.value


class ControllerMachine(RuleBasedStateMachine):
    report = ControllerFuzzReport()

    @initialize(tip=st.tuples(st.floats(-0.01, 0.04), st.floats(-0.02, 0.02), st.floats(0.005, 0.04)),
                ciac=st.booleans(), window=st.integers(1, 12))
    def build(self, tip: tuple, ciac: bool, window: int) -> None:
        self.report.runs += 1
        base_tip = np.linalg.inv(SCENE.T_world_psm(ARM)) @ np.append(np.array(tip) + SCENE.T_world_task[:3, 3], 1.0)
        self.bed = ControllerBed(aim_joints(base_tip[:3]), scene=SCENE)
        self.assist = None
        if ciac:
            self.surgemes = Surgemes()
            T_psm_task = np.linalg.inv(SCENE.T_world_psm(ARM)) @ SCENE.T_world_task
            blender = CiacBlender(TASK, BetaConfidence(window, 1.0, 1.0, 1.0, 1.0, 1.0))
            self.assist = CiacAssistance(blender, T_psm_task, self.surgemes, self.bed.link.mapping)
            self.bed.controller.assistance[ARM] = self.assist
        self.position, self.velocity = np.zeros(3), np.zeros(3)
        self.rotation = self._aligned()
        self.gripper, self.present, self.clutch, self.streaming = 0.3, True, False, True
        self.pending = b""  # the second half of a frame split across two reads
        self.judge = SetpointJudge(self.report)

    def teardown(self) -> None:
        if hasattr(self, "bed"):
            self.bed.close()

    # -- the master ------------------------------------------------------------------
    def _aligned(self) -> np.ndarray:
        """The hand rotation aligned with the tool (A^T R_tool), so teleoperation may engage."""
        q = self.bed.psm.position[:6]
        return self.bed.link.mapping.R_psm_master.T @ kinematics.forward(np.array(q))[:3, :3]

    def _values(self) -> list[float]:
        return [*self.position.tolist(), *self.rotation.ravel().tolist(), *self.velocity.tolist(), 0.0, 0.0, 0.0,
                self.gripper, 0.0]

    def _buttons(self) -> int:
        return int((Buttons.PRESENCE if self.present else 0) | (Buttons.CLUTCH if self.clutch else 0))

    def _tick(self, period: float = PERIOD, frame: bytes | None = None, valid: bool = True) -> None:
        """One tick: this tick's master bytes (the streamed sample unless `frame` is given)."""
        if frame is None and self.streaming:
            self.position = self.position + self.velocity * period
            frame = self.bed.master.state(self.bed.clock.now() + period, self._values(), self._buttons())
        completed = False
        if frame is not None:
            frame, completed = self.pending + frame, bool(valid)
            self.pending = b""
        elif self.pending:
            frame, completed, self.pending = self.pending, True, b""
        setpoints = self.bed.tick(period, frame)
        now, judge = self.bed.clock.now(), self.judge
        if completed:
            judge.sample(now, self.present, self.clutch)
        judge.heartbeat(now, *self.bed.psm.last_heartbeat)
        record = self.assist.record() if self.assist is not None else None
        judge.check(now, period, self.bed.controller.state(ARM), setpoints, record["lambda"] if record else None)

    def _run(self, ticks: int) -> None:
        """`ticks` streamed ticks; in FAULT only a few (the latch is checked each tick, and a run
        spends its budget better on what leads to and from a FAULT than on waiting in it)."""
        if self.bed.controller.state(ARM) is SupervisorState.FAULT:
            ticks = min(ticks, 3)
        for _ in range(ticks):
            self._tick()

    def _count(self, name: str) -> None:
        self.report.rules[name] += 1

    # -- rules: the master -------------------------------------------------------------
    @rule(velocity=st.tuples(*[st.floats(-0.3, 0.3)] * 3), ticks=st.integers(1, 40))
    def move(self, velocity: tuple, ticks: int) -> None:
        self._count("move")
        self.velocity = np.array(velocity)
        self._run(ticks)

    @rule(offset=st.tuples(*[st.floats(-0.3, 0.3)] * 3))
    def jump(self, offset: tuple) -> None:
        self._count("jump")
        self.position = self.position + np.array(offset)
        self._run(3)

    @rule(rotvec=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
    def rotate(self, rotvec: tuple) -> None:
        self._count("rotate")
        self.rotation = Rotation.from_rotvec(rotvec).as_matrix() @ self.rotation
        self._run(3)

    @rule(ticks=st.integers(1, 40))
    def align(self, ticks: int) -> None:
        self._count("align")
        self.rotation = self._aligned()
        self._run(ticks)

    @rule(angle=st.floats(-2.0, 3.0))
    def gripper_angle(self, angle: float) -> None:
        self._count("gripper")
        self.gripper = angle
        self._run(2)

    @rule()
    def toggle_clutch(self) -> None:
        self._count("clutch")
        self.clutch = not self.clutch
        self._run(2)

    @rule()
    def toggle_presence(self) -> None:
        self._count("presence")
        self.present = not self.present
        self._run(2)

    @rule(ticks=st.integers(1, 60))
    def silence(self, ticks: int) -> None:
        self._count("master_silent")
        self.streaming = False
        self._run(ticks)
        self.streaming = True

    @rule(field_=st.integers(0, 19), value=st.sampled_from([math.nan, math.inf, -math.inf]))
    def non_finite_frame(self, field_: int, value: float) -> None:
        self._count("non_finite_frame")
        values = self._values()
        values[field_] = value
        self._tick(frame=self.bed.master.state(self.bed.clock.now() + PERIOD, values, self._buttons()), valid=False)

    @rule(entry=st.integers(3, 11), delta=st.sampled_from([1e-4, -0.05, 0.5, 2.0]))
    def bent_rotation_frame(self, entry: int, delta: float) -> None:
        self._count("bent_rotation_frame")
        values = self._values()
        values[entry] += delta
        self._tick(frame=self.bed.master.state(self.bed.clock.now() + PERIOD, values, self._buttons()), valid=False)

    @rule(buttons=st.integers(16, 2**32 - 1))
    def bad_buttons_frame(self, buttons: int) -> None:
        self._count("bad_buttons_frame")
        self._tick(frame=self.bed.master.state(self.bed.clock.now() + PERIOD, self._values(), buttons), valid=False)

    @rule(data=st.binary(min_size=1, max_size=400))
    def garbage(self, data: bytes) -> None:
        self._count("garbage")
        self._tick(frame=data.replace(b"S", b"s"), valid=False)  # no magic: it cannot hide a frame

    @rule(cut=st.integers(1, 200))
    def split_frame(self, cut: int) -> None:
        self._count("split_frame")
        frame = self.bed.master.state(self.bed.clock.now() + PERIOD, self._values(), self._buttons())
        self.pending = frame[cut:]
        self._tick(frame=frame[:cut], valid=False)
        self._tick(frame=b"", valid=True)  # the rest arrives with the next read

    # -- rules: camera, surgeme, operator ----------------------------------------------
    @precondition(lambda self: self.assist is not None)
    @rule(keydot=st.booleans(), board=st.booleans(), ticks=st.integers(1, 30))
    def camera_result(self, keydot: bool, board: bool, ticks: int) -> None:
        self._count("camera_result")
        self.assist.observe(keydot, board)  # what Controller._see hands over after tracking a frame
        self._run(ticks)

    @precondition(lambda self: self.assist is not None)
    @rule(surgeme=st.one_of(st.none(), st.sampled_from(list(Surgeme))))
    def surgeme(self, surgeme: Surgeme | None) -> None:
        self._count("surgeme")
        self.surgemes.value = surgeme
        self._run(5)

    @rule()
    def reset(self) -> None:
        """The operator acknowledges a fault: the only way out of FAULT."""
        self._count("reset")
        self.judge.reset(self.bed.controller.state(ARM) is SupervisorState.FAULT)
        self.bed.controller.reset(ARM, self.bed.clock.now())
        self._run(2)

    # -- rules: the PSM and its bus ------------------------------------------------------
    @rule(ticks=LONG_GAP)
    def heartbeat_missing(self, ticks: int) -> None:
        self._count("heartbeat_missing")
        self.bed.psm.heartbeats = False
        self._run(ticks)
        self.bed.psm.heartbeats = True

    @rule(ticks=LONG_GAP)
    def feedback_missing(self, ticks: int) -> None:
        self._count("feedback_missing")
        self.bed.psm.feedback = False
        self._run(ticks)
        self.bed.psm.feedback = True

    @rule()
    def reboot(self) -> None:
        self._count("reboot")
        self.bed.psm.reboot(self.bed.clock.now() + PERIOD)
        self._run(25)

    @rule(state=st.sampled_from(["DISABLED", "FAULT"]))
    def heartbeat_reports(self, state: str) -> None:
        """The PSM leaves ENABLED without a FAULT frame; only its heartbeat says so."""
        self._count(f"heartbeat_{state}")
        if self.bed.psm.state == "ENABLED":  # a firmware leaves FAULT only by DISABLE or a reboot
            self.bed.psm.state = state
        self._run(15)

    @rule(code=st.sampled_from(["TRACKING_ERROR", "JOINT_LIMIT", "WATCHDOG", "POWER", "ESTOP"]))
    def fault_frame(self, code: str) -> None:
        self._count("fault_frame")
        self.bed.psm.fault(code)
        self.judge.latch(f"FAULT frame {code}")
        self._run(5)

    @rule(error_class=st.integers(1, 0x1FF))
    def can_error_frame(self, error_class: int) -> None:
        self._count("can_error_frame")
        self.bed.psm.error_frame(error_class)
        self.judge.latch("CAN error frame")
        self._run(5)

    @rule(joint=st.integers(0, 5), amount=st.floats(-0.8, 0.8))
    def joint_pushed(self, joint: int, amount: float) -> None:
        self._count("joint_pushed")
        self.bed.psm.push(joint, amount)
        self._run(5)

    # -- rules: time ---------------------------------------------------------------------
    @rule(period=st.one_of(st.floats(0.0015, 0.05), st.floats(0.05, 3.0)))
    def clock_step(self, period: float) -> None:
        """One tick of a stalled loop: `period` s pass between two updates."""
        self._count("clock_step")
        self._tick(period)
        self._run(2)


def run_controller_fuzz(examples: int, steps: int = 30, shrink: bool = False) -> ControllerFuzzReport:
    """`examples` runs of up to `steps` rules; every distinct falsified invariant in `failures`
    (hypothesis prints each failing run's steps)."""

    class Machine(ControllerMachine):
        report = ControllerFuzzReport()

    try:
        run_state_machine_as_test(Machine, settings=budget(examples, steps, shrink))
    except Exception as error:  # noqa: BLE001 - falsified invariants (a group if several): report them
        Machine.report.failures.extend(_describe(e) for e in getattr(error, "exceptions", [error]))
    return Machine.report


def _describe(error: BaseException) -> str:
    """The falsified invariant and the steps that led to it (hypothesis attaches them as notes)."""
    return "\n".join([f"{type(error).__name__}: {error}", *getattr(error, "__notes__", [])])
