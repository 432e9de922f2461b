"""In-process devices for controller unit tests: a master fed real frame bytes, a PSM that follows.

`FakeMaster` decodes with the real `StreamDecoder` (so its reject counters are the
ones the controller reads in the lab), or hands over a sample unchecked (`deliver`), as
a master without a validating decoder would. `FakePsm` follows every setpoint exactly
one tick later, refuses out-of-limit setpoints as `PsmClient` does, and has knobs for
silence, reboot, faults, error frames, refused sends and a following offset.
"""
from __future__ import annotations

import math
from collections import Counter, deque

import numpy as np

from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.controller import ArmLink, Controller
from controller.link_budget import LinkBudget
from controller.safety import ArmSupervisor
from controller.teleop import TeleopMapping
from firmware_io.clock import SimulatedClock
from firmware_io.psm_bus import FaultReport, JointState, PsmHealth, Pose
from firmware_io.psm_limits import limit_violation
from firmware_io.sigma7 import MasterHealth, integrity_rejects
from firmware_io.sigma7_frames import (
    Buttons,
    FrameType,
    Sigma7State,
    StreamDecoder,
    encode_state,
)

PERIOD = 0.001
Q0 = [0.1, -0.1, 0.12, 0.2, 0.1, -0.1, 0.3]  # six joints and the jaw, well inside the limits
#: PSM base seen from the camera: turned, so that transposing it anywhere would show
R_CAMERA_PSM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


class FakeMaster:
    def __init__(self, clock: SimulatedClock) -> None:
        self.clock = clock
        self.decoder: StreamDecoder[Sigma7State] = StreamDecoder(FrameType.STATE)
        self.latest: Sigma7State | None = None
        self.received_at = -math.inf
        self._wire = bytearray()
        self._health = MasterHealth()

    def send(self, data: bytes) -> None:
        """Bytes that reach the controller's socket before its next poll."""
        self._wire += data

    def deliver(self, state: Sigma7State) -> None:
        """A sample handed over without any check (a master whose decoder does not validate)."""
        self.latest, self.received_at = state, self.clock.now()

    def poll(self) -> Sigma7State | None:
        states = self.decoder.feed(bytes(self._wire))
        self._wire.clear()
        if states:
            self.latest, self.received_at = states[-1], self.clock.now()
        return self.latest if states else None

    def age(self) -> float:
        return math.inf if self.latest is None else self.clock.now() - self.received_at

    def stale(self) -> bool:
        return self.age() > 0.030

    def health(self) -> MasterHealth:
        self._health.age, self._health.integrity_rejects = self.age(), integrity_rejects(self.decoder.rejected)
        return self._health

    def send_force(self, force, torque, gripper_force) -> bool:
        return True


class FakePsm:
    def __init__(self, clock: SimulatedClock, q0: list[float] = Q0) -> None:
        self.clock = clock
        self.robot_state: str | None = "DISABLED"
        self.fault: FaultReport | None = None
        self.rejected: Counter[str] = Counter()
        self.bus_errors = 0
        self.send_errors = 0
        self.q = list(q0)
        self.offset = [0.0] * 7  # added to the measured joints (a slipping cable)
        self.heartbeat = self.feedback = True
        self.refuse_sends = False
        self.setpoints: list[tuple[float, list[float]]] = []
        self.commands: list[tuple[float, str]] = []
        self._heartbeat_time = self._state_time = -math.inf
        self._health = PsmHealth()

    def poll(self) -> None:
        now = self.clock.now()
        if self.heartbeat:
            self._heartbeat_time = now
        if self.feedback:
            self._state_time = now

    def heartbeat_age(self) -> float:
        return self.clock.now() - self._heartbeat_time

    def state_age(self) -> float:
        return self.clock.now() - self._state_time

    def health(self) -> PsmHealth:
        h = self._health
        h.robot_state, h.fault_code = self.robot_state, self.fault_code
        h.fault_time = -math.inf if self.fault is None else self.fault.timestamp
        h.heartbeat_age, h.state_age = self.heartbeat_age(), self.state_age()
        h.bus_errors, h.send_errors = self.bus_errors, self.send_errors
        return h

    def measured_jp(self) -> tuple[float, ...]:
        return tuple(q + o for q, o in zip(self.q, self.offset))

    def measured_js(self) -> JointState:
        m = self.measured_jp()
        return JointState(np.array(m[:6]), np.zeros(6), m[6], 0.0, self._state_time)

    def measured_cp(self) -> Pose:
        return Pose(kinematics.forward(self.measured_js().position), self._state_time)

    def servo_jp(self, q, jaw: float) -> None:
        values = [*np.asarray(q, dtype=float).tolist(), float(jaw)]
        problem = limit_violation(values[:6], values[6])
        if problem is not None:
            raise ValueError(problem[1])
        if self.refuse_sends:
            self.send_errors += 1
            return
        self.setpoints.append((self.clock.now(), values))
        if self.robot_state == "ENABLED":
            self.q = values

    @property
    def fault_code(self) -> str | None:
        return None if self.fault is None else self.fault.code

    @fault_code.setter
    def fault_code(self, code: str | None) -> None:
        """A FAULT frame with `code` received now (None: cleared)."""
        self.fault = None if code is None else FaultReport(code, None, None, self.clock.now())

    def enable(self) -> None:
        self.fault = None
        self.commands.append((self.clock.now(), "ENABLE"))
        if self.robot_state == "DISABLED":
            self.robot_state = "ENABLED"

    def disable(self) -> None:
        self.commands.append((self.clock.now(), "DISABLE"))
        self.robot_state = "DISABLED"


class Bed:
    """One arm: a FakeMaster and a FakePsm under the production Controller, ticked at 1 kHz."""

    def __init__(self, budget: LinkBudget | None = None, **supervisor) -> None:
        self.clock = SimulatedClock()
        self.master, self.psm = FakeMaster(self.clock), FakePsm(self.clock)
        mapping = TeleopMapping(R_CAMERA_PSM.T, 0.3)
        self.link = ArmLink(1, self.master, self.psm, mapping, ArmSupervisor(1, **supervisor),
                            budget=budget or LinkBudget())
        self.controller = Controller([self.link])
        #: the master rotation aligned with the tool at Q0
        self.aligned = aligned_master_rotation(mapping.R_psm_master, kinematics.forward(np.array(Q0[:6])))
        self.hand = np.zeros(3)
        self.rotation = self.aligned
        self.buttons = Buttons.PRESENCE
        self.delay = 0.0  # the link's delay: a frame arrives this long after the device sampled it
        self.sequence = 0
        self._line: deque[tuple[float, bytes]] = deque()

    def sample(self, now: float) -> Sigma7State:
        self.sequence += 1
        return Sigma7State(self.hand, self.rotation, np.zeros(3), np.zeros(3), 0.3, 0.0, self.buttons,
                           sequence=self.sequence, timestamp=now)

    def tick(self, period: float = PERIOD, stream: bool = True) -> float:
        """One tick: the device samples now (if `stream`), due frames arrive, the controller acts."""
        now = self.clock.advance(period)
        if stream:
            self._line.append((now + self.delay, encode_state(self.sample(now))))
        while self._line and self._line[0][0] <= now + 1e-12:
            self.master.send(self._line.popleft()[1])
        self.controller.update(now, period)
        return now

    def run(self, seconds: float, **kwargs) -> float:
        now = self.clock.now()
        for _ in range(round(seconds / PERIOD)):
            now = self.tick(**kwargs)
        return now

    @property
    def state(self) -> str:
        return self.link.supervisor.state.value

    def events(self, kind: str) -> list:
        found = [e for e in self.link.supervisor.events if e.kind == kind]
        return found + [e for e in self.controller.events if e.kind == kind]

    def tip(self) -> np.ndarray:
        return kinematics.forward(np.array(self.psm.q[:6]))[:3, 3]


def rotation_about_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def engaged_bed(delay: float = 0.0, budget: LinkBudget | None = None, **supervisor) -> Bed:
    """A bed run until teleoperation engaged (20 ms without link delay: the arm enables on the
    first tick, homes on the second, and the aligned hand engages it)."""
    bed = Bed(budget, **supervisor)
    bed.delay = delay
    bed.run(0.02 + delay)
    assert bed.state == "ENABLED", bed.link.supervisor.events
    return bed
