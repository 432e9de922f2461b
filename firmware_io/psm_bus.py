"""The controller's side of one PSM's joint bus: CRTK verbs over python-can frames.

`PsmClient` takes any `can.BusABC` (virtual in CI, socketcan in the lab: configuration
only) and never blocks: `poll()` drains what has arrived, the verbs read the latest
state or send one frame. Every state carries the injected clock's time at which it was
received, so the supervisor can judge staleness (`state_age`, `heartbeat_age`).

Bad traffic is counted, never raised: `rejected` counts decode failures by reason,
`bus_errors` counts CAN error frames, `send_errors` counts frames the bus refused (the
PSM's own watchdog makes a lost setpoint safe). `health()` gathers what the safety
supervisor judges each tick (state, fault, ages, error counts) into one `PsmHealth`
refreshed in place. Targets are checked before they reach the bus: non-finite or
out-of-limit joint values raise ValueError.

Cartesian verbs need kinematics, which belongs to the controller; firmware_io may not
import it, so the controller passes its kinematics in (the `Kinematics` protocol).
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import can
import numpy as np

from firmware_io.bus_drain import drain
from firmware_io.clock import Clock
from firmware_io.psm_codec import FaultFrame, HeartbeatFrame, PsmCodec, StateFrame
from firmware_io.psm_limits import limit_violation


@dataclass(frozen=True, slots=True)
class JointState:
    """Joint positions (6,) and velocities (6,) in rad and m (insertion), jaw apart."""

    position: np.ndarray
    velocity: np.ndarray
    jaw: float
    jaw_velocity: float
    timestamp: float


class Pose(NamedTuple):
    """Tool-tip pose `T` (4x4) in the PSM base (RCM) frame, with the time of its joints (a
    tuple: C-IAC asks for one every tick, and a frozen dataclass costs three times as much)."""

    T: np.ndarray
    timestamp: float


@dataclass(frozen=True, slots=True)
class FaultReport:
    code: str
    joint: int | None
    value: float | None
    timestamp: float


class Kinematics(Protocol):
    """Forward and inverse kinematics of the arm (the controller's kinematics module fits)."""

    def forward(self, q: Sequence[float]) -> np.ndarray: ...

    def inverse(self, pose: np.ndarray, q_seed: np.ndarray | None = None) -> np.ndarray: ...


class PsmNotReady(RuntimeError):
    """A verb needs something that has not happened yet (no state received, no kinematics)."""


@dataclass(slots=True)
class PsmHealth:
    """What the safety supervisor reads of a PSM each tick.

    A client keeps one instance and refreshes it in place on every `health()` (the
    controller asks 1000 times a second per arm: no allocation); copy it to keep it.
    """

    robot_state: str | None = None  # BOOT, DISABLED, ENABLED or FAULT from the heartbeat
    fault_code: str | None = None  # of the latest FAULT frame, until the next ENABLE
    fault_time: float = -math.inf  # when the client received that FAULT frame
    heartbeat_age: float = math.inf
    state_age: float = math.inf  # s since the newest joint state arrived
    bus_errors: int = 0  # CAN error frames (cumulative)
    send_errors: int = 0  # frames the bus refused (cumulative)


@runtime_checkable
class PsmJoints(Protocol):
    """What the controller uses of one PSM: the real client and any fake share this."""

    @property
    def robot_state(self) -> str | None: ...

    def poll(self) -> None: ...

    def health(self) -> PsmHealth: ...

    def heartbeat_age(self) -> float: ...

    def measured_js(self) -> JointState: ...

    def measured_jp(self) -> tuple[float, ...]: ...

    def measured_cp(self) -> Pose: ...

    def servo_jp(self, q: np.ndarray, jaw: float) -> None: ...

    def enable(self) -> None: ...

    def disable(self) -> None: ...


class PsmClient:
    """One arm's client. `arm` is 1 (PSM1, right) or 2 (PSM2, left)."""

    def __init__(self, bus: can.BusABC, arm: int, clock: Clock, kinematics: Kinematics | None = None) -> None:
        self._bus = bus
        self._codec = PsmCodec(arm)
        self._decode = self._codec.decode
        self._setpoint_message = self._codec.setpoint_message
        self._clock = clock
        self._kinematics = kinematics
        self.arm = arm
        self.rejected: Counter[str] = Counter()
        self.bus_errors = 0
        self.send_errors = 0
        self.fault: FaultReport | None = None
        self._health = PsmHealth()
        self._robot_state: str | None = None
        self._state: StateFrame | None = None
        self._state_time = -math.inf
        self._measured: JointState | None = None  # built lazily from _state
        self._heartbeat_counter: int | None = None
        self._heartbeat_time = -math.inf
        self._setpoint_values: list[float] | None = None  # 6 joints + jaw, as sent
        self._setpoint_time = -math.inf
        self._setpoint: JointState | None = None  # built lazily from _setpoint_values
        self._setpoint_seq = 0
        self._command_seq = 0

    # --- receiving ------------------------------------------------------------------
    def poll(self) -> None:
        """Drain every frame pending on the bus and update the state; never blocks or raises."""
        try:
            drain(self._bus, self._decode, self._on_frame, self._clock.now(), self)
        except (can.CanError, OSError):
            # a broken link (e.g. socketcand's TCP connection): count it; the heartbeat
            # stops arriving, so the supervisor faults the arm on its own timeout
            self.rejected["recv_error"] += 1

    def _on_frame(self, msg: can.Message, frame: object, now: float) -> None:
        cls = frame.__class__
        if cls is StateFrame:  # the 1 kHz frame first, handled here
            last = self._state
            if last is not None and not 0 < (frame.sequence - last.sequence) % 65536 < 32768:
                self.rejected["stale_sequence"] += 1
            else:
                self._state, self._state_time, self._measured = frame, now, None
        elif cls is str:
            self.rejected[frame] += 1
        elif cls is HeartbeatFrame:
            self._on_heartbeat(frame, now)
        elif cls is FaultFrame:  # the arm is in FAULT now, not at its next heartbeat
            self.fault, self._robot_state = FaultReport(frame.code, frame.joint, frame.value, now), "FAULT"
        else:  # a SETPOINT or COMMAND of this arm sent by someone else
            self.rejected["unexpected_frame"] += 1

    def _on_heartbeat(self, frame: HeartbeatFrame, now: float) -> None:
        if frame.counter == self._heartbeat_counter and frame.state == self._robot_state:
            self.rejected["stale_heartbeat"] += 1  # a frozen counter is a hung PSM, not a live one
            return
        if frame.state == "BOOT":  # a rebooted PSM restarts its sequence numbers; its old state is void
            self._state, self._state_time, self._measured = None, -math.inf, None
        self._heartbeat_counter, self._heartbeat_time, self._robot_state = frame.counter, now, frame.state

    @property
    def robot_state(self) -> str | None:
        """BOOT, DISABLED, ENABLED or FAULT from the latest heartbeat or FAULT frame; None before."""
        return self._robot_state

    @property
    def fault_code(self) -> str | None:
        """Code of the latest FAULT frame; cleared only by `enable()` (an explicit reset)."""
        return None if self.fault is None else self.fault.code

    def heartbeat_age(self) -> float:
        return self._clock.now() - self._heartbeat_time

    def state_age(self) -> float:
        return self._clock.now() - self._state_time

    def health(self) -> PsmHealth:
        """State, fault, ages and error counts, refreshed in place; both ages from one clock
        reading (the same instant)."""
        h, fault = self._health, self.fault
        h.robot_state = self._robot_state
        if fault is None:
            h.fault_code, h.fault_time = None, -math.inf
        else:
            h.fault_code, h.fault_time = fault.code, fault.timestamp
        now = self._clock.now()
        h.heartbeat_age, h.state_age = now - self._heartbeat_time, now - self._state_time
        h.bus_errors, h.send_errors = self.bus_errors, self.send_errors
        return h

    def measured_jp(self) -> tuple[float, ...]:
        """The latest measured joint positions as plain floats, the six joints then the jaw
        (the STATE frame's own tuple: no arrays built); PsmNotReady before the first STATE."""
        if self._state is None:
            raise PsmNotReady(f"PSM{self.arm}: no joint state received yet")
        return self._state.position

    def measured_js(self) -> JointState:
        """The latest measured (encoder) joint state; PsmNotReady before the first STATE."""
        if self._measured is None:
            if self._state is None:
                raise PsmNotReady(f"PSM{self.arm}: no joint state received yet")
            p, v = self._state.position, self._state.velocity
            self._measured = JointState(np.array(p[:6]), np.array(v[:6]), p[6], v[6], self._state_time)
        return self._measured

    def setpoint_js(self) -> JointState:
        """The last setpoint sent (velocity is not commanded: zeros); PsmNotReady before one."""
        if self._setpoint is None:
            if self._setpoint_values is None:
                raise PsmNotReady(f"PSM{self.arm}: no setpoint sent yet")
            values = self._setpoint_values
            self._setpoint = JointState(np.array(values[:6]), np.zeros(6), values[6], 0.0, self._setpoint_time)
        return self._setpoint

    def measured_cp(self) -> Pose:
        """Tool-tip pose from the measured joints (encoders, so cable stretch and all); the
        kinematics take `measured_jp`'s floats as they are (C-IAC asks every tick, and
        `measured_js` builds two arrays and a JointState)."""
        forward = self._require_kinematics().forward
        return Pose(forward(self.measured_jp()[:6]), self._state_time)

    def setpoint_cp(self) -> Pose:
        forward = self._require_kinematics().forward
        js = self.setpoint_js()
        return Pose(forward(js.position), js.timestamp)

    def _require_kinematics(self) -> Kinematics:
        if self._kinematics is None:
            raise PsmNotReady(f"PSM{self.arm}: Cartesian verbs need the kinematics passed to PsmClient")
        return self._kinematics

    # --- sending --------------------------------------------------------------------
    def servo_jp(self, q: np.ndarray, jaw: float) -> None:
        """Send a joint setpoint (6 joints, jaw); ValueError if any value is non-finite or out of limits."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise ValueError(f"PSM{self.arm} servo_jp needs 6 joint values, got shape {q.shape}")
        values = q.tolist()
        jaw = float(jaw)
        problem = limit_violation(values, jaw)
        if problem is not None:
            raise ValueError(f"PSM{self.arm} servo_jp refused: {problem[1]}")
        self._setpoint_seq = seq = (self._setpoint_seq + 1) & 0xFFFF
        values.append(jaw)
        self._send(self._setpoint_message(seq, values))
        self._setpoint_values, self._setpoint_time, self._setpoint = values, self._clock.now(), None

    def servo_cp(self, T: np.ndarray, jaw: float) -> None:
        """Send the joint setpoint that puts the tool tip at `T`; the kinematics' error if unreachable."""
        if self._setpoint_values is not None:
            seed: np.ndarray | None = self.setpoint_js().position
        else:
            seed = None if self._state is None else self.measured_js().position
        self.servo_jp(self._require_kinematics().inverse(T, q_seed=seed), jaw)

    def enable(self) -> None:
        """Ask the PSM to enable; also clears `fault` (the PSM leaves FAULT only via DISABLE, ENABLE)."""
        self.fault = None
        self._send_command("ENABLE")

    def disable(self) -> None:
        self._send_command("DISABLE")

    def estop(self) -> None:
        self._send_command("ESTOP")

    def _send_command(self, command: str) -> None:
        self._command_seq = (self._command_seq + 1) & 0xFFFF
        self._send(self._codec.command(self._command_seq, command))

    def _send(self, msg: can.Message) -> None:
        try:
            self._bus.send(msg, timeout=0)
        except (can.CanError, OSError):
            self.send_errors += 1
