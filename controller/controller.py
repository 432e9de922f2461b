"""The production controller: `update(now, period)` once per 1 kHz tick, time injected.

It reads both sigma.7 masters and both PSMs through their `firmware_io` clients, lets
the per-arm safety supervisor (controller.safety) decide what is allowed, turns master
motion into tool targets (traditional teleoperation, optionally reshaped by an
assistance such as C-IAC) and commands the PSMs in joint space. It never reads a clock
and never imports the harness: the same object runs lock-step in CI and in the lab.

Besides the supervisor's transitions (`safety_events()`), the controller reports what it
refused or changed as `ControllerEvent`s in `events` (arm 0: the whole controller). The
first event of an episode of a kind is kept; its repeats, until a servo of that arm
without it, are counted in `repeats`. The budget, camera and overrun kinds are
reported once per switch or episode.

The kinds, when each is detected and what follows, are tabled in `controller.safety`.

Marker tracking and the recogniser are not run on the tick: `_see` hands each new frame
to a `VisionWorker`, `_recognise` each 20 Hz sample of the devices to a
`RecognitionWorker` (features, window and forward pass; controller.workers), and the
tick acts on their results when they count.

Joint commands: every setpoint is within the joint limits and within
JOINT_VELOCITY_LIMITS * min(period, 2 * nominal) of the previous one, per joint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from controller import kinematics
from controller.alignment import aligned_master_rotation, alignment_angle
from controller.arm_link import ArmCommand, ArmLink, sample_ok
from controller.link_budget import CameraWatch
from controller.loop_timing import LoopTiming
from controller.safety import ALIGNING, DISABLED, ENABLED, FAULT, HOMING, SafetyEvent, SupervisorState
from controller.teleop import TeleopMapping
from controller.vision import MarkerTracker, Refusal, VisionResult
from controller.vision_worker import VisionWorker
from controller.workers import INLINE, Processing
from firmware_io.endoscope import FrameSource
from firmware_io.psm_bus import PsmNotReady
from firmware_io.psm_limits import JAW_LIMITS, limit_violation
from firmware_io.sigma7_frames import ORTHONORMAL_TOL, Buttons, rotation_error

if TYPE_CHECKING:  # torch loads only where a recogniser is really used
    from controller.recognition.online import OnlineSurgemeClassifier
    from controller.recognition_worker import RecognitionWorker


#: seconds between ENABLE requests while an arm still reports DISABLED
ENABLE_RETRY = 0.1
_CAMERA_FAULTS = (Refusal.FROZEN, Refusal.STALE)
_PRESENCE, _CLUTCH = Buttons.PRESENCE.value, Buttons.CLUTCH.value


class Assistance(Protocol):
    """Reshapes the human's tool target of one arm (C-IAC); the identity is traditional teleop.

    `live` False: the arm is held (clutch, absent operator, HOLD); `autonomy` False: a
    budget is broken, so the human's target must come back unchanged (lambda 0)."""

    def target(
        self, now: float, arm: int, human: np.ndarray, measured: np.ndarray, master, live: bool = True,
        autonomy: bool = True,
    ) -> np.ndarray: ...

    def observe(self, keydot_seen: bool, charuco_seen: bool) -> None: ...

    def record(self) -> dict: ...


@dataclass
class CameraInput:
    """The endoscope feed, the tracker that turns each new frame into marker visibility, and
    the watch that switches autonomy off when the feed stops or freezes."""

    source: FrameSource
    tracker: MarkerTracker
    latest: VisionResult | None = None
    watch: CameraWatch = field(default_factory=CameraWatch)


@dataclass
class ControllerEvent:
    time: float
    arm: int
    kind: str
    detail: str


class Controller:
    """Bimanual teleoperation of two PSMs from two sigma.7 masters.

    Marker tracking and the recogniser's forward pass run behind workers
    (`controller.workers`): `vision` and `recognition` say how their results reach the
    tick (inline by default; a thread, deterministic in lock-step or as ready at wall
    clock). Assigning `camera` or `recogniser` gives it a new worker; `close()` joins them.
    """

    def __init__(
        self,
        links: list[ArmLink],
        assistance: dict[int, Assistance] | None = None,
        camera: CameraInput | None = None,
        recogniser: OnlineSurgemeClassifier | None = None,
        nominal_period: float = 0.001,
        vision: Processing = INLINE,
        recognition: Processing = INLINE,
    ) -> None:
        for link in links:
            if link.limiter.nominal_period != nominal_period:
                raise ValueError(f"PSM{link.arm}'s rate limiter assumes a {link.limiter.nominal_period} s period, "
                                 f"the controller {nominal_period} s")
        self.links = {link.arm: link for link in links}
        self.assistance = assistance or {}
        self.vision_processing, self.recognition_processing = vision, recognition
        self.vision: VisionWorker | None = None
        self.recognition: RecognitionWorker | None = None
        self._camera: CameraInput | None = None
        self._recogniser: OnlineSurgemeClassifier | None = None
        self.camera = camera
        self.recogniser = recogniser
        self.timing = LoopTiming(nominal_period)
        self.events: list[ControllerEvent] = []
        self.repeats: dict[tuple[int, str], int] = {}
        self._episode: dict[int, set[str]] = {arm: set() for arm in self.links}

    # -- the slow steps' workers ---------------------------------------------------------
    @property
    def camera(self) -> CameraInput | None:
        return self._camera

    @camera.setter
    def camera(self, camera: CameraInput | None) -> None:
        if self.vision is not None:
            self.vision.close()
        self._camera = camera
        self.vision = VisionWorker(camera.tracker, self.vision_processing) if camera is not None else None

    @property
    def recogniser(self) -> OnlineSurgemeClassifier | None:
        return self._recogniser

    @recogniser.setter
    def recogniser(self, recogniser: OnlineSurgemeClassifier | None) -> None:
        if self.recognition is not None:
            self.recognition.close()
        self._recogniser, self.recognition = recogniser, None
        if recogniser is not None:
            from controller.recognition_worker import RecognitionWorker  # imports torch

            self.recognition = RecognitionWorker(recogniser, self.recognition_processing)

    def close(self) -> None:
        """Join the workers' threads (what is queued is dropped); idempotent."""
        for worker in (self.vision, self.recognition):
            if worker is not None:
                worker.close()

    # -- one tick -----------------------------------------------------------------
    def update(self, now: float, period: float) -> None:
        """Read every device, decide, and command; never blocks at wall clock (in lock-step a
        tick waits for a worker's result that counts at its time: controller.workers)."""
        late = self.timing.tick(now, period)
        if late is not None:
            self._report(now, 0, "overrun", f"tick {late * 1e3:.2f} ms after the last "
                                            f"(limit {self.timing.limit * 1e3:.2f} ms)")
        for link in self.links.values():
            link.master.poll()
            link.psm.poll()
        if self._camera is not None:
            self._see(now)
        recognition = self.recognition
        if recognition is not None:
            if self._recogniser.due(now):
                self._recognise(now)
            recognition.poll(now)
        for link in self.links.values():
            self._update_arm(now, period, link)
        for worker in (self.vision, recognition):
            if worker is not None:
                worker.dispatch()

    def _see(self, now: float) -> None:
        """Hand a new frame, if one came, to the tracker's worker; tell the assistance what
        the results that count now saw (the feed's watch times the results)."""
        camera, vision = self._camera, self.vision
        frame = camera.source.read()
        if frame is not None:
            vision.submit(frame, now)
        results = vision.results(now)
        if not results:
            if camera.watch.tick(now):
                self._report(now, 0, "camera_stale", camera.watch.reason)
            return
        for result in results:
            camera.latest = result
            if camera.watch.frame(now, result.board.reason in _CAMERA_FAULTS):
                self._report(now, 0, "camera_ok" if camera.watch.ok else "camera_stale", camera.watch.reason)
            for assist in self.assistance.values():
                assist.observe(result.keydot_seen, result.board_seen)

    def _recognise(self, now: float) -> None:
        """Give the recogniser its 20 Hz sample: both masters and both PSMs' measured joints
        (left, right); features, window and forward pass are its worker's."""
        right, left = self.links[1], self.links[2]
        master_right, master_left = right.master.latest, left.master.latest
        if master_right is None or master_left is None:
            return
        try:
            joints_right, joints_left = right.psm.measured_jp(), left.psm.measured_jp()
        except PsmNotReady:
            return
        self.recognition.sample(now, master_left, master_right, joints_left, joints_right)

    def _report(self, now: float, arm: int, kind: str, detail: str) -> None:
        self.events.append(ControllerEvent(now, arm, kind, detail))

    def _event(self, now: float, arm: int, kind: str, detail: str) -> None:
        """Keep the first event of an episode of `kind`; repeats until a servo without it
        are only counted in `repeats`."""
        episode = self._episode[arm]
        if kind in episode:
            self.repeats[(arm, kind)] = self.repeats.get((arm, kind), 0) + 1
            return
        episode.add(kind)
        self.events.append(ControllerEvent(now, arm, kind, detail))

    def _judge_sample(self, now: float, link: ArmLink, state_m) -> None:
        """Check a new master sample once, note what the supervisor reads of it, and time it
        against the link budget (the master's age is this tick's health snapshot)."""
        h = link.health
        link.sample = state_m
        link.sample_ok = ok = state_m is not None and sample_ok(state_m)
        buttons = int(state_m.buttons) if ok else 0  # a plain int: enum flag arithmetic costs microseconds
        h.present, h.clutch = bool(buttons & _PRESENCE), bool(buttons & _CLUTCH)
        h.master_valid = ok or state_m is None
        if state_m is None:
            return
        if not ok:
            self._event(now, link.arm, "refused", "master sample non-finite or its rotation not orthonormal")
            return
        budget = link.budget
        if budget.sample(now - h.master.age, state_m.timestamp):
            self._report(now, link.arm, "link_ok" if budget.ok else "link_budget", budget.reason)

    def _update_arm(self, now: float, period: float, link: ArmLink) -> None:
        psm, master, h, supervisor = link.psm, link.master, link.health, link.supervisor
        h.master, h.psm = master.health(), psm.health()
        state_m = master.latest
        if state_m is not link.sample:
            self._judge_sample(now, link, state_m)
        usable = link.sample_ok
        h.homed = link.command is not None
        if supervisor.state is ALIGNING and usable and h.homed:
            h.alignment = alignment_angle(self._wanted(link), state_m.rotation)
        else:
            h.alignment = math.inf
        state = supervisor.evaluate(now, h)
        if state is DISABLED:
            self._request_enable(now, link)
            return
        if state is HOMING and link.command is None:
            self._home(now, link)
        if state is not FAULT and link.command is not None:
            self._check_tracking(now, link)
            state = supervisor.state
        if state is FAULT:
            self._stop(link)
            return
        if link.command is None:
            return
        assist = self.assistance.get(link.arm)
        camera = self._camera
        autonomy = link.budget.ok and (camera is None or camera.watch.ok)
        if state is not ENABLED or not usable:
            if link.mapping.engaged:
                link.mapping.disengage()
            if assist is not None and usable:  # its confidence keeps following the camera
                assist.target(now, link.arm, self._pose(link), psm.measured_cp().T, state_m, live=False,
                              autonomy=autonomy)
            self._hold(link)
            return
        if not link.mapping.engaged:
            link.mapping.engage(state_m.position, state_m.rotation, self._pose(link))
            link.settled = None
        if assist is not None:
            target = link.mapping.target(state_m.position, state_m.rotation)
            target = assist.target(now, link.arm, target, psm.measured_cp().T, state_m, autonomy=autonomy)
            self._servo(now, period, link, target, state_m.gripper_angle)
            return
        key = (state_m.position.tobytes(), state_m.rotation.tobytes(), state_m.gripper_angle)
        settled = link.settled
        if settled is not None and settled[0] == key and settled[1] is link.command:
            self._hold(link)  # what the full path would send again, bit for bit
            return
        self._servo(now, period, link, link.mapping.target(state_m.position, state_m.rotation), state_m.gripper_angle)
        link.settled = None if self._episode[link.arm] else (key, link.command)

    def _pose(self, link: ArmLink) -> np.ndarray:
        """The tool pose of the last setpoint (cached: it is asked for every tick of a hold)."""
        command = link.command
        if command.pose is None:
            command.pose = kinematics.forward(command.q)
        return command.pose

    def _wanted(self, link: ArmLink) -> list[float]:
        command = link.command
        if command.wanted is None:
            R = aligned_master_rotation(link.mapping.R_psm_master, self._pose(link))
            command.wanted = R.ravel().tolist()
        return command.wanted

    def _home(self, now: float, link: ArmLink) -> None:
        """Take fresh measured joints as the setpoint to hold; FAULT if they are not valid."""
        if link.health.psm.state_age > link.supervisor.state_timeout:  # this tick's snapshot
            return  # no joint state since the arm enabled yet (the supervisor times this out)
        values = list(link.psm.measured_jp())
        problem = limit_violation(values[:6], values[6])
        if problem is not None:
            link.supervisor.fault(now, "bad_feedback", f"PSM{link.arm} measured {problem[1]}")
            return
        link.command = ArmCommand.of(values)
        link.tracking.reset()

    def _check_tracking(self, now: float, link: ArmLink) -> None:
        if link.health.psm.state_age > link.supervisor.state_timeout:  # this tick's snapshot
            return  # the supervisor faults missing feedback on its own
        problem = link.tracking.check(now, link.command.values, link.psm.measured_jp())  # the jaw is not read
        if problem is not None:
            link.supervisor.fault(now, "tracking_error", f"PSM{link.arm} {problem}")

    def _stop(self, link: ArmLink) -> None:
        """FAULT: disengage and send one DISABLE; no motion frame follows."""
        link.mapping.disengage()
        if not link.disable_sent:
            link.psm.disable()
            link.disable_sent = True

    def _request_enable(self, now: float, link: ArmLink) -> None:
        """Ask a DISABLED arm to enable, again every `ENABLE_RETRY` s until its heartbeat says so."""
        if link.psm.robot_state != "DISABLED" or link.disable_sent:
            return
        if link.enable_sent_at is None or now - link.enable_sent_at >= ENABLE_RETRY:
            link.psm.enable()
            link.enable_sent_at = now

    def _hold(self, link: ArmLink) -> None:
        """Repeat the last setpoint: the arm stays still and its watchdog stays fed."""
        link.psm.servo_jp(link.command.q, link.command.jaw)

    def _servo(self, now: float, period: float, link: ArmLink, target: np.ndarray, gripper: float) -> None:
        arm = link.arm
        jaw = TeleopMapping.jaw(gripper)
        if not math.isfinite(jaw):
            self._event(now, arm, "refused", "non-finite jaw target")
            self._hold(link)
            return
        clamped = jaw != gripper
        if clamped:
            self._event(now, arm, "clamped", f"gripper {gripper:.3f} rad clamped to the jaw limits {JAW_LIMITS}")
        err, det = rotation_error(target[:3, :3])
        if not (err < ORTHONORMAL_TOL and det > 0.0):
            self._event(now, arm, "refused", f"target rotation not orthonormal (|R^T R - I| = {err:.2g})")
            self._hold(link)
            return
        try:  # also refuses a non-finite pose
            q = kinematics.inverse(target, q_seed=link.command.q)
        except kinematics.KinematicsError as error:
            self._event(now, arm, "ik_failed", str(error))
            self._hold(link)
            return
        values, joint = link.limiter.limit(link.command.values, [*q.tolist(), jaw], period)
        if joint is not None:
            self._event(now, arm, "rate_limited", f"joint {joint} step beyond its velocity bound: clipped")
            q = np.array(values[:6])
        try:
            link.psm.servo_jp(q, values[6])
        except ValueError as error:  # the client's own limit check; never reached in normal use
            self._event(now, arm, "refused", str(error))
            self._hold(link)
            return
        link.command = ArmCommand(q, values[6], values)
        episode = self._episode[arm]
        if episode:  # the arm moved: every episode but the ones still going on this tick ends
            kept = {kind for kind, on in (("clamped", clamped), ("rate_limited", joint is not None)) if on}
            episode.intersection_update(kept)

    # -- the operator's console -----------------------------------------------------
    def reset(self, arm: int, now: float) -> None:
        """Acknowledge a FAULT of `arm`: DISABLED again, so the arm re-enables and re-homes."""
        link = self.links[arm]
        if link.supervisor.state is not FAULT:
            return
        link.supervisor.reset(now)
        link.command, link.enable_sent_at, link.disable_sent = None, None, False
        link.tracking.reset()
        link.mapping.disengage()

    # -- what the recorder and the metrics read ------------------------------------------
    def safety_events(self) -> list[SafetyEvent]:
        return sorted((e for link in self.links.values() for e in link.supervisor.events), key=lambda e: e.time)

    def state(self, arm: int) -> SupervisorState:
        return self.links[arm].supervisor.state
