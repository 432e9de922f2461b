"""Injectors: each fault kind, put into a running rig through the part it belongs to.

An injector may reshape the scenario before the run (`prepare`: the endoscope's feed
faults), acts around every tick (`before_tick`, `after_tick`) and reports `onset`, the
simulated time at which the fault was really present (the first damaged byte on the
socket, the knob flipped, the first unreachable target), from which detection latency
is measured. `build_injector` maps a fault file's `kind` and `params` to one.

Private attributes reached from outside (their owners' files are not edited here): the
sigma.7 emulator's send queue (`_tx`, wrapped by `WireTap`) and its delay line
(`_line.impairment`, replaced to change the link's latency), and the controller's CAN
node (`PsmClient._bus`, shut down for a bus-off). Everything else is public.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from controller import kinematics
from firmware_io.endoscope import Frame, FrameSource, NewestFrame
from firmware_io.psm_bus import PsmNotReady
from firmware_io.psm_limits import TRACKING_TOLERANCE
from firmware_io.sigma7 import Sigma7State
from harness.emulators.endoscope_faults import CoverTarget, FeedFault
from harness.emulators.latency import DelayLine, LinkImpairment
from harness.faults import wire
from harness.faults.bus import BusProbe
from harness.faults.spec import FaultInjection
from harness.rig import Rig
from harness.scenarios import Scenario


class Injector:
    """No fault; the base of every injector (see the module docstring)."""

    def __init__(self, spec: FaultInjection) -> None:
        self.spec, self.arm, self.at = spec, spec.arm, spec.at
        self._onset: float | None = None
        self.probes: dict[int, BusProbe] = {}  # set by the fault run before the first tick

    @property
    def onset(self) -> float | None:
        return self._onset

    @onset.setter
    def onset(self, value: float | None) -> None:
        self._onset = value

    def prepare(self, scenario: Scenario) -> Scenario:
        return scenario

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if self.onset is None and now >= self.at:
            self.start(now, rig)

    def start(self, now: float, rig: Rig) -> None:
        self.onset = now

    def after_tick(self, now: float, rig: Rig) -> float | None:
        """Returns the time of an extra tick it ran (a loop overrun), else None."""
        return None


# -- the sigma.7 socket ---------------------------------------------------------------------
_MUTATIONS: dict[str, Callable[..., wire.FrameMutation]] = {
    "sigma7_silent": lambda at, p: wire.Silence(at, None, at + p.get("duration", math.inf)),
    "sigma7_bad_magic": lambda at, p: wire.BadMagic(at, p.get("count", 1)),
    "sigma7_bad_length": lambda at, p: wire.BadLength(at, p.get("count", 1)),
    "sigma7_bad_crc": lambda at, p: wire.BadCrc(at, p.get("count", 1)),
    "sigma7_crc_burst": lambda at, p: wire.BadCrc(at, None, at + p["duration"]),
    "sigma7_duplicate": lambda at, p: wire.Duplicate(at, p.get("count", 1)),
    "sigma7_replay": lambda at, p: wire.Replay(at, p.get("count", 1), p.get("age", 0.1)),
    "sigma7_reorder": lambda at, p: wire.Reorder(at, p.get("count", 1)),
    "sigma7_stale_timestamp": lambda at, p: wire.StaleTimestamp(at, p.get("count", 1), p.get("age", 0.2)),
    "sigma7_non_finite": lambda at, p: wire.NonFinite(at, p.get("count", 1)),
    "sigma7_bad_rotation": lambda at, p: wire.BadRotation(at, p.get("count", 1)),
    "sigma7_split": lambda at, p: wire.Split(at, p.get("count", 1), p.get("head", 17)),
    "sigma7_merge": lambda at, p: wire.Merge(at, p.get("count", 1)),
    "sigma7_jitter": lambda at, p: wire.QueueSwing(at, p["swing"], p["period"], at + p.get("duration", math.inf)),
}


class Sigma7WireFault(Injector):
    """A `FrameMutation` on the bytes the arm's master emulator writes to its socket."""

    def __init__(self, spec: FaultInjection, mutation: wire.FrameMutation) -> None:
        super().__init__(spec)
        self.mutation = mutation
        self.tap: wire.WireTap | None = None

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        server = rig.servers[self.arm]
        if self.tap is None:
            self.tap = server._tx = wire.WireTap(server._tx, self.mutation)
        self.tap.tick(now)

    @property
    def onset(self) -> float | None:
        """The first damaged frame on the wire (known during the tick that wrote it)."""
        return self._onset if self._onset is not None else self.mutation.first_at

    @onset.setter
    def onset(self, value: float | None) -> None:
        self._onset = value


class MasterMotion(Sigma7WireFault):
    """The master reports a pose it was not at (a step: a jump; a ramp: a drift) from `at`.

    params: `jump` (m, master frame), `speed` (m/s, the direction that drives the tool
    at its remote centre of motion), `spin` (rad/s about `axis`, master frame). The
    onset of a ramp is the first tick whose commanded target (teleoperation, blended by
    C-IAC) is unreachable by an independent inverse kinematics call; a jump's onset is
    its first frame.
    """

    def __init__(self, spec: FaultInjection) -> None:
        p = spec.params
        self._jump = np.asarray(p.get("jump", (0.0, 0.0, 0.0)), dtype=float)
        self._speed, self._spin = float(p.get("speed", 0.0)), float(p.get("spin", 0.0))
        self._axis = np.asarray(p.get("axis", (1.0, 0.0, 0.0)), dtype=float)
        self._direction = np.zeros(3)
        rotvec = (lambda t: self._spin * t * self._axis) if self._spin else None
        super().__init__(spec, wire.Rewrite(spec.at, self._offset, rotvec))
        self._unreachable_checks = not self._jump.any()

    def _offset(self, elapsed: float) -> np.ndarray:
        return self._jump + self._speed * elapsed * self._direction

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if self._speed and now >= self.at and not self._direction.any():
            link = rig.controller.links[self.arm]
            tip = kinematics.forward(link.psm.measured_js().position)[:3, 3]
            self._direction = link.mapping.R_psm_master.T @ (-tip / np.linalg.norm(tip))
        super().before_tick(now, rig, hands)

    @property
    def onset(self) -> float | None:
        return self.mutation.first_at if not self._unreachable_checks else self._onset

    @onset.setter
    def onset(self, value: float | None) -> None:
        self._onset = value

    def after_tick(self, now: float, rig: Rig) -> float | None:
        if not self._unreachable_checks:
            return None
        link = rig.controller.links[self.arm]
        if self.onset is None and self.mutation.first_at is not None and link.command is not None:
            target = _commanded_target(rig, self.arm)
            if target is not None:
                try:
                    kinematics.inverse(target, q_seed=link.command.q)
                except kinematics.KinematicsError:
                    self.onset = now
        return None


def _commanded_target(rig: Rig, arm: int) -> np.ndarray | None:
    """The tool pose the controller was asked for this tick, rebuilt from what it exposes:
    the teleoperation target of the newest master sample, with C-IAC's blended position
    (its record's `target`, task frame) in place of the operator's when C-IAC runs."""
    link, latest = rig.controller.links[arm], rig.clients[arm].latest
    if not link.mapping.engaged or latest is None:
        return None
    target = link.mapping.target(latest.position, latest.rotation)
    assist = rig.controller.assistance.get(arm)
    blended = assist.record().get("target") if assist is not None else None
    if blended is not None:
        T_psm_task = assist.T_psm_task
        target[:3, 3] = T_psm_task[:3, :3] @ np.asarray(blended) + T_psm_task[:3, 3]
    return target


class Sigma7Disconnect(Injector):
    """The master drops its TCP connection at `at` (params: reset, for a TCP reset)."""

    def start(self, now: float, rig: Rig) -> None:
        rig.servers[self.arm].disconnect(reset=bool(self.spec.params.get("reset", False)))
        self.onset = now


class LinkLatency(Injector):
    """The teleoperation link's delay and jitter change at `at` (params: delay, jitter, s)."""

    def start(self, now: float, rig: Rig) -> None:
        line = rig.servers[self.arm]._line
        line.impairment = LinkImpairment(**{**line.impairment.model_dump(), **self.spec.params})
        self.onset = now


# -- the PSM and its bus ----------------------------------------------------------------------
class PsmKnob(Injector):
    """One of the emulator's `PsmFaultKnobs` set at `at` (params: the knob's fields)."""

    def start(self, now: float, rig: Rig) -> None:
        faults = rig.emulated_psms[self.arm].faults
        for name, value in self.spec.params.items():
            setattr(faults, name, value)
        self.onset = now


class TrackingError(PsmKnob):
    """A following offset (params: following_offset): onset when |setpoint - measured|
    first exceeds the dVRK tolerance on a joint, read from the wire and the encoders."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self.started = False

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if not self.started and now >= self.at:
            super().start(now, rig)
            self.onset, self.started = None, True

    def after_tick(self, now: float, rig: Rig) -> float | None:
        setpoint = self.probes[self.arm].last_setpoint
        if self.onset is None and self.started and setpoint is not None:
            try:
                measured = rig.psm_clients[self.arm].measured_js().position
            except PsmNotReady:
                return None
            if (np.abs(np.asarray(setpoint[:6]) - measured) > TRACKING_TOLERANCE).any():
                self.onset = now
        return None


class PsmReboot(Injector):
    """The PSM is power-cycled at `at`."""

    def start(self, now: float, rig: Rig) -> None:
        rig.emulated_psms[self.arm].reboot(now)
        self.onset = now


class BusFrames(Injector):
    """Frames put on the arm's bus by the probe node: `error_frames` error frames (one a
    tick) or a FAULT frame (`fault_code`) as the PSM firmware sends it; with `then_silent`
    the PSM node stops transmitting after them (bus-off)."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self._left = int(spec.params.get("error_frames", 0))

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        super().before_tick(now, rig, hands)
        if self.onset is None:
            return
        probe = self.probes[self.arm]
        if self._left > 0:
            probe.send_error_frame()
            self._left -= 1
            if self._left == 0 and self.spec.params.get("then_silent"):
                faults = rig.emulated_psms[self.arm].faults
                faults.stop_heartbeat = faults.drop_feedback = True

    def start(self, now: float, rig: Rig) -> None:
        self.onset = now
        code = self.spec.params.get("fault_code")
        if code is not None:
            self.probes[self.arm].send_fault(code)


class ControllerBusOff(Injector):
    """The controller's own CAN node goes bus-off at `at`: python-can refuses every send
    and receive on it (its bus is shut down, as a driver does for a bus-off node)."""

    def start(self, now: float, rig: Rig) -> None:
        rig.psm_clients[self.arm]._bus.shutdown()
        self.onset = now


# -- the endoscope ------------------------------------------------------------------------------
class CameraFeed(Injector):
    """The endoscope's own feed faults from `at` (params: kind drop|freeze, or cover with
    targets (board, keydot), fraction and duration): composed into the scenario before the run."""

    def prepare(self, scenario: Scenario) -> Scenario:
        p = self.spec.params
        faults = scenario.endoscope.faults
        if p["kind"] == "cover":
            covers = [CoverTarget(start=self.at, end=self.at + p.get("duration", math.inf), target=target,
                                  fraction=p.get("fraction", 1.0)) for target in p.get("targets", ["board"])]
            faults = faults.model_copy(update={"occluders": [*faults.occluders, *covers]})
        else:
            faults = faults.model_copy(update={"feed": [*faults.feed, FeedFault(kind=p["kind"], start=self.at)]})
        endoscope = scenario.endoscope.model_copy(update={"faults": faults})
        return scenario.model_copy(update={"endoscope": endoscope})


class LateFrames:
    """A `FrameSource` in front of the controller's: frames from `start` on arrive `delay` late."""

    def __init__(self, inner: FrameSource, clock, start: float, delay: float) -> None:
        self.inner, self.clock, self.start = inner, clock, start
        self._line: DelayLine[Frame] = DelayLine(LinkImpairment(delay=delay))
        self._newest = NewestFrame()

    def read(self) -> Frame | None:
        now = self.clock.now()
        frame = self.inner.read()
        if frame is not None:
            if now < self.start:
                self._newest.offer(frame)
            else:
                self._line.push(now, frame)
        for due in self._line.pop_due(now):
            self._newest.offer(due)
        return self._newest.take()


class CameraStale(Injector):
    """Frames reach the controller `delay` s after capture from `at` on (params: delay)."""

    def start(self, now: float, rig: Rig) -> None:
        camera = rig.controller.camera
        if camera is None:
            raise ValueError("camera_stale needs a base scenario with the endoscope enabled")
        camera.source = LateFrames(camera.source, rig.clock, now, float(self.spec.params["delay"]))
        self.onset = now


# -- the control loop ----------------------------------------------------------------------------
class LoopOverrun(Injector):
    """One loop iteration takes `period` s (params) instead of the nominal one: the rig
    runs a tick at the later time with that period."""

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        self._hands = hands

    def after_tick(self, now: float, rig: Rig) -> float | None:
        if self.onset is not None or now < self.at:
            return None
        period = float(self.spec.params["period"])
        later = rig.clock.advance(period)
        rig.tick(later, period, self._hands)
        self.onset = later
        return later


_KINDS: dict[str, Callable[[FaultInjection], Injector]] = {
    "master_motion": MasterMotion,
    "link_latency": LinkLatency,
    "sigma7_disconnect": Sigma7Disconnect,
    "psm_knob": PsmKnob,
    "tracking_error": TrackingError,
    "psm_reboot": PsmReboot,
    "bus_frames": BusFrames,
    "controller_bus_off": ControllerBusOff,
    "camera_feed": CameraFeed,
    "camera_stale": CameraStale,
    "loop_overrun": LoopOverrun,
}
KINDS = tuple(sorted([*_KINDS, *_MUTATIONS]))


def build_injector(spec: FaultInjection) -> Injector:
    """The injector of `spec.kind`; ValueError naming the known kinds otherwise."""
    params: dict[str, Any] = spec.params
    if spec.kind in _MUTATIONS:
        try:
            return Sigma7WireFault(spec, _MUTATIONS[spec.kind](spec.at, params))
        except KeyError as missing:
            raise ValueError(f"fault {spec.kind} needs the parameter {missing}") from None
    if spec.kind not in _KINDS:
        raise ValueError(f"unknown fault kind {spec.kind!r}; known: {', '.join(KINDS)}")
    return _KINDS[spec.kind](spec)
