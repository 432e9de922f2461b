"""A hypothesis state machine over the whole production controller, judged on the bus.

Each example builds a real `Controller` on real links (`ControllerBed`: a TCP master
writing raw bytes and a python-can virtual bus to a scripted PSM per arm), for PSM1
alone or for both arms, plain or authenticated, optionally with C-IAC attached to
PSM1, and drives it with rules (each on a drawn arm): hand motion and jumps, rotations
and alignment, non-finite fields, bent rotations, undefined buttons, garbage bytes,
frames split across reads, replayed frames, forged tags, clutch, presence, a silent
master, camera results and surgemes, missing heartbeats, heartbeats reporting BOOT,
DISABLED or FAULT, FAULT frames, CAN error frames, a lost joint feedback, a joint
pushed off its setpoint, the operator's reset, and clock steps up to seconds (a
stalled loop).

Every tick's SETPOINT frames, as they really went on the bus, are judged by
`harness.fuzzing.setpoint_judge.SetpointJudge` (its docstring lists the invariants).
"""
from __future__ import annotations

import collections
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
from controller.alignment import aligned_master_rotation
from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence
from controller.safety import SupervisorState
from controller.surgeme import Surgeme
from harness.fuzzing.budget import budget
from harness.fuzzing.controller_bed import ControllerBed, Hand, Surgemes
from harness.fuzzing.setpoint_judge import PERIOD, ControllerFuzzReport, SetpointJudge
from harness.lockstep.rig import aim_joints
from harness.scene import PARKED_TIPS, Scene

SCENE = Scene()
TASK = CiacConfig(
    entry_points=tuple((0.01 * k, 0.0, 0.0) for k in range(1, 5)),
    workspace_lo=(-0.03, -0.04, -0.005), workspace_hi=(0.07, 0.04, 0.05),
    positioning_height=0.004, handoff_height=0.015, pull_height=0.02, intent_backend="scalar",
)
#: the pre-shared key of authenticated runs (a key file's content: printable, no whitespace)
KEY = b"ciac-fuzz-sigma7-pre-shared-key-0123456789"
#: the arm a rule acts on (PSM1 in a run that has only PSM1)
ARMS = st.integers(1, 2)
#: ticks of a missing heartbeat or joint state: short ones, and ones around the 100 ms timeouts
LONG_GAP = st.one_of(st.integers(1, 20), st.integers(95, 115))


class ControllerMachine(RuleBasedStateMachine):
    report = ControllerFuzzReport()

    @initialize(tip=st.tuples(st.floats(-0.01, 0.04), st.floats(-0.02, 0.02), st.floats(0.005, 0.04)),
                bimanual=st.booleans(), authenticated=st.booleans(), ciac=st.booleans(), window=st.integers(1, 12))
    def build(self, tip: tuple, bimanual: bool, authenticated: bool, ciac: bool, window: int) -> None:
        self.report.runs += 1
        tips = {1: np.array(tip) + SCENE.T_world_task[:3, 3], 2: PARKED_TIPS[2]}
        self.arms = (1, 2) if bimanual else (1,)
        starts = {arm: aim_joints((np.linalg.inv(SCENE.T_world_psm(arm)) @ np.append(tips[arm], 1.0))[:3])
                  for arm in self.arms}
        self.keyed = authenticated
        self.bed = ControllerBed(starts, scene=SCENE, key=KEY if authenticated else None)
        self.assist = None
        if ciac:  # on PSM1, as the runner attaches it
            self.surgemes = Surgemes()
            T_psm_task = np.linalg.inv(SCENE.T_world_psm(1)) @ SCENE.T_world_task
            blender = CiacBlender(TASK, BetaConfidence(window, 1.0, 1.0, 1.0, 1.0, 1.0))
            self.assist = CiacAssistance(blender, T_psm_task, self.surgemes, self.bed.links[1].mapping)
            self.bed.controller.assistance[1] = self.assist
        self.hands = {arm: Hand(self._aligned(arm)) for arm in self.arms}
        self.sent: dict[int, collections.deque[bytes]] = {arm: collections.deque(maxlen=64) for arm in self.arms}
        self.judges = {arm: SetpointJudge(self.report) for arm in self.arms}

    def teardown(self) -> None:
        if hasattr(self, "bed"):
            self.bed.close()

    # -- ticking -----------------------------------------------------------------------
    def _arm(self, arm: int) -> int:
        """The drawn arm if this run has it, else PSM1."""
        return arm if arm in self.arms else 1

    def _aligned(self, arm: int) -> np.ndarray:
        """The hand rotation aligned with the tool, so teleoperation may engage."""
        q = np.array(self.bed.psms[arm].position[:6])
        return aligned_master_rotation(self.bed.links[arm].mapping.R_psm_master, kinematics.forward(q))

    def _frame(self, arm: int, values: list[float] | None = None, buttons: int | None = None) -> bytes:
        """A STATE frame for the next tick: the hand's sample unless values or buttons are given."""
        hand = self.hands[arm]
        return self.bed.masters[arm].state(self.bed.clock.now() + PERIOD, values or hand.values(),
                                           hand.buttons() if buttons is None else buttons)

    def _tick(self, period: float = PERIOD, special: dict[int, tuple[bytes, bool]] | None = None) -> None:
        """One tick: each master streams its hand's sample unless `special` gives (bytes, whether
        they complete a valid frame)."""
        special = special or {}
        frames, completed = {}, {}
        for arm, hand in self.hands.items():
            if arm in special:
                frames[arm], completed[arm] = special[arm]
            elif hand.streaming:
                hand.position = hand.position + hand.velocity * period
                frames[arm] = self.bed.masters[arm].state(self.bed.clock.now() + period, hand.values(),
                                                          hand.buttons())
                completed[arm] = True
                self.sent[arm].append(frames[arm])
            else:
                frames[arm], completed[arm] = None, False
        setpoints = self.bed.tick(period, frames)
        now = self.bed.clock.now()
        for arm, judge in self.judges.items():
            hand = self.hands[arm]
            if completed[arm]:
                judge.sample(now, hand.present, hand.clutch)
            judge.heartbeat(now, *self.bed.psms[arm].last_heartbeat)
            record = self.assist.record() if self.assist is not None and arm == 1 else None
            judge.check(now, period, self.bed.controller.state(arm), setpoints[arm],
                        record["lambda"] if record else None)

    def _run(self, ticks: int) -> None:
        """`ticks` streamed ticks; with every arm in FAULT only a few (the latch is checked each
        tick, and a run spends its budget better on what leads to and from a FAULT)."""
        if all(self.bed.controller.state(arm) is SupervisorState.FAULT for arm in self.arms):
            ticks = min(ticks, 3)
        for _ in range(ticks):
            self._tick()

    def _count(self, name: str) -> None:
        self.report.rules[name] += 1

    # -- rules: the masters --------------------------------------------------------------
    @rule(arm=ARMS, velocity=st.tuples(*[st.floats(-0.3, 0.3)] * 3), ticks=st.integers(1, 40))
    def move(self, arm: int, velocity: tuple, ticks: int) -> None:
        self._count("move")
        self.hands[self._arm(arm)].velocity = np.array(velocity)
        self._run(ticks)

    @rule(arm=ARMS, offset=st.tuples(*[st.floats(-0.3, 0.3)] * 3))
    def jump(self, arm: int, offset: tuple) -> None:
        self._count("jump")
        hand = self.hands[self._arm(arm)]
        hand.position = hand.position + np.array(offset)
        self._run(3)

    @rule(arm=ARMS, rotvec=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
    def rotate(self, arm: int, rotvec: tuple) -> None:
        self._count("rotate")
        hand = self.hands[self._arm(arm)]
        hand.rotation = Rotation.from_rotvec(rotvec).as_matrix() @ hand.rotation
        self._run(3)

    @rule(arm=ARMS, ticks=st.integers(1, 40))
    def align(self, arm: int, ticks: int) -> None:
        self._count("align")
        arm = self._arm(arm)
        self.hands[arm].rotation = self._aligned(arm)
        self._run(ticks)

    @rule(arm=ARMS, angle=st.floats(-2.0, 3.0))
    def gripper_angle(self, arm: int, angle: float) -> None:
        self._count("gripper")
        self.hands[self._arm(arm)].gripper = angle
        self._run(2)

    @rule(arm=ARMS)
    def toggle_clutch(self, arm: int) -> None:
        self._count("clutch")
        hand = self.hands[self._arm(arm)]
        hand.clutch = not hand.clutch
        self._run(2)

    @rule(arm=ARMS)
    def toggle_presence(self, arm: int) -> None:
        self._count("presence")
        hand = self.hands[self._arm(arm)]
        hand.present = not hand.present
        self._run(2)

    @rule(arm=ARMS, ticks=st.integers(1, 60))
    def silence(self, arm: int, ticks: int) -> None:
        self._count("master_silent")
        hand = self.hands[self._arm(arm)]
        hand.streaming = False
        self._run(ticks)
        hand.streaming = True

    @rule(arm=ARMS, field_=st.integers(0, 19), value=st.sampled_from([math.nan, math.inf, -math.inf]))
    def non_finite_frame(self, arm: int, field_: int, value: float) -> None:
        self._count("non_finite_frame")
        arm = self._arm(arm)
        values = self.hands[arm].values()
        values[field_] = value
        self._tick(special={arm: (self._frame(arm, values), False)})

    @rule(arm=ARMS, entry=st.integers(3, 11), delta=st.sampled_from([1e-4, -0.05, 0.5, 2.0]))
    def bent_rotation_frame(self, arm: int, entry: int, delta: float) -> None:
        self._count("bent_rotation_frame")
        arm = self._arm(arm)
        values = self.hands[arm].values()
        values[entry] += delta
        self._tick(special={arm: (self._frame(arm, values), False)})

    @rule(arm=ARMS, buttons=st.integers(16, 2**32 - 1))
    def bad_buttons_frame(self, arm: int, buttons: int) -> None:
        self._count("bad_buttons_frame")
        arm = self._arm(arm)
        self._tick(special={arm: (self._frame(arm, buttons=buttons), False)})

    @rule(arm=ARMS, data=st.binary(min_size=1, max_size=400))
    def garbage(self, arm: int, data: bytes) -> None:
        self._count("garbage")
        self._tick(special={self._arm(arm): (data.replace(b"S", b"s"), False)})  # no magic: it hides no frame

    @rule(arm=ARMS, back=st.integers(1, 64))
    def replayed_frame(self, arm: int, back: int) -> None:
        """An earlier frame sent again (a replay): its sequence is old, it must be refused."""
        self._count("replayed_frame")
        arm = self._arm(arm)
        sent = self.sent[arm]
        if sent:
            self._tick(special={arm: (sent[-min(back, len(sent))], False)})

    @precondition(lambda self: self.keyed)
    @rule(arm=ARMS, tag=st.binary(min_size=32, max_size=32))
    def forged_frame(self, arm: int, tag: bytes) -> None:
        """A frame without the key: a made-up HMAC tag (and a valid CRC)."""
        self._count("forged_frame")
        arm = self._arm(arm)
        hand = self.hands[arm]
        frame = self.bed.masters[arm].forged(self.bed.clock.now() + PERIOD, hand.values(), hand.buttons(), tag)
        self._tick(special={arm: (frame, False)})

    @rule(arm=ARMS, cut=st.integers(1, 200))
    def split_frame(self, arm: int, cut: int) -> None:
        self._count("split_frame")
        arm = self._arm(arm)
        frame = self._frame(arm)
        whole = cut >= len(frame)  # a cut past the end sends the whole frame in the first read
        self._tick(special={arm: (frame[:cut], whole)})
        self._tick(special={arm: (frame[cut:], not whole)})  # the rest arrives with the next read
        self.sent[arm].append(frame)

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

    @rule(arm=ARMS)
    def reset(self, arm: int) -> None:
        """The operator acknowledges a fault: the only way out of FAULT."""
        self._count("reset")
        arm = self._arm(arm)
        self.judges[arm].reset(self.bed.controller.state(arm) is SupervisorState.FAULT)
        self.bed.controller.reset(arm, self.bed.clock.now())
        self._run(2)

    # -- rules: the PSMs and their buses --------------------------------------------------
    @rule(arm=ARMS, ticks=LONG_GAP)
    def heartbeat_missing(self, arm: int, ticks: int) -> None:
        self._count("heartbeat_missing")
        psm = self.bed.psms[self._arm(arm)]
        psm.heartbeats = False
        self._run(ticks)
        psm.heartbeats = True

    @rule(arm=ARMS, ticks=LONG_GAP)
    def feedback_missing(self, arm: int, ticks: int) -> None:
        self._count("feedback_missing")
        psm = self.bed.psms[self._arm(arm)]
        psm.feedback = False
        self._run(ticks)
        psm.feedback = True

    @rule(arm=ARMS)
    def reboot(self, arm: int) -> None:
        self._count("reboot")
        self.bed.psms[self._arm(arm)].reboot(self.bed.clock.now() + PERIOD)
        self._run(25)

    @rule(arm=ARMS, state=st.sampled_from(["DISABLED", "FAULT"]))
    def heartbeat_reports(self, arm: int, state: str) -> None:
        """The PSM leaves ENABLED without a FAULT frame; only its heartbeat says so."""
        self._count(f"heartbeat_{state}")
        psm = self.bed.psms[self._arm(arm)]
        if psm.state == "ENABLED":  # a firmware leaves FAULT only by DISABLE or a reboot
            psm.state = state
        self._run(15)

    @rule(arm=ARMS, code=st.sampled_from(["TRACKING_ERROR", "JOINT_LIMIT", "WATCHDOG", "POWER", "ESTOP"]))
    def fault_frame(self, arm: int, code: str) -> None:
        self._count("fault_frame")
        arm = self._arm(arm)
        self.bed.psms[arm].fault(code)
        self.judges[arm].latch(f"FAULT frame {code}")
        self._run(5)

    @rule(arm=ARMS, error_class=st.integers(1, 0x1FF))
    def can_error_frame(self, arm: int, error_class: int) -> None:
        self._count("can_error_frame")
        arm = self._arm(arm)
        self.bed.psms[arm].error_frame(error_class)
        self.judges[arm].latch("CAN error frame")
        self._run(5)

    @rule(arm=ARMS, joint=st.integers(0, 5), amount=st.floats(-0.8, 0.8))
    def joint_pushed(self, arm: int, joint: int, amount: float) -> None:
        self._count("joint_pushed")
        self.bed.psms[self._arm(arm)].push(joint, amount)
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
