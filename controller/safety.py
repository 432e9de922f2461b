"""The safety supervisor: what the controller may do with one arm this tick, and why.

One `ArmSupervisor` per arm. The controller fills the arm's `ArmHealth` in place every
tick (no allocation) and calls `evaluate(now, health)`; controller-side detections that
need the kinematics (tracking error, bad joint feedback) call `fault(now, kind, reason)`.

States and transitions (checked in this order every tick; the first that applies wins):

| from                      | condition (kind of the event)                                  | to       |
|---------------------------|----------------------------------------------------------------|----------|
| FAULT                     | nothing: only `reset()` leaves it (`reset`)                     | DISABLED |
| any but FAULT             | a FAULT frame from the PSM received after the last reset        | FAULT    |
|                           | (`psm_fault`; the code the reset acknowledged is cleared by the |          |
|                           | next ENABLE)                                                    |          |
| any but FAULT             | new CAN error frame(s) on the bus (`bus_error`)                 | FAULT    |
| any but FAULT             | sends refused on `send_error_ticks` ticks in a row (`bus_off`)  | FAULT    |
| HOMING..HOLD              | heartbeat older than `heartbeat_timeout` (`heartbeat_lost`)     | FAULT    |
| HOMING..HOLD              | heartbeat reports BOOT (`psm_reboot`), DISABLED or FAULT        | FAULT    |
|                           | (`psm_left_enabled`) instead of ENABLED                         |          |
| HOMING..HOLD              | joint state older than `state_timeout` (`feedback_lost`)        | FAULT    |
| DISABLED                  | fresh heartbeat reports ENABLED (`arm_enabled`)                 | HOMING   |
| HOMING                    | measured joints taken as the held setpoint (`homed`)            | ALIGNING |
| ALIGNING, ENABLED         | master silent past `watchdog` (`master_silent`; a master never | HOLD     |
|                           | heard from keeps ALIGNING waiting), newest sample non-finite   |          |
|                           | or not a rotation (`master_invalid`), or `reject_limit`        |          |
|                           | integrity rejects within `reject_window` (`master_rejects`)    |          |
| HOLD                      | master fresh and valid, no reject for `reject_window`           | ALIGNING |
|                           | (`master_back`)                                                 |          |
| ENABLED                   | clutch pressed (`clutch`) or operator absent (`absent`)         | ALIGNING |
| ALIGNING                  | present, no clutch, master within `align_tolerance` of the      | ENABLED  |
|                           | tool (`engaged`)                                                |          |

"HOMING..HOLD" means HOMING, ALIGNING, ENABLED and HOLD. Controller-side detections
latch FAULT through `fault()`: `tracking_error` (|setpoint - measured| beyond the dVRK
tolerances for `TrackingMonitor.persistence`) and `bad_feedback` (measured joints
non-finite or outside the limits when homing).

What each state allows: DISABLED sends ENABLE requests and no motion; HOMING takes the
measured joints as the setpoint (the firmware enables at its encoders, so the dVRK's
homing move is not needed: nothing moves); ALIGNING and HOLD repeat the last setpoint
(the arm stays still, its watchdog stays fed); ENABLED teleoperates; FAULT sends one
DISABLE and then nothing at all. HOMING is left within one tick of the first joint state.

Detection bounds (defaults): master silent -> HOLD `watchdog` (30 ms) after the last
valid sample arrived; an invalid sample -> HOLD on the tick it is read; decoder rejects
-> HOLD on the tick the `reject_limit`-th (3) integrity reject within `reject_window`
(100 ms) is read (ordering rejects, i.e. duplicate, old or stale, are only refused by
the decoder: a jittery link reorders frames without being broken); heartbeat -> FAULT
`heartbeat_timeout` (100 ms) after the last heartbeat; fault frame, BOOT or error frame
-> FAULT on the tick it is read (<= 1 ms after it reaches the bus); bus-off ->
FAULT after `send_error_ticks` (3) ticks; tracking error -> FAULT `persistence` (5 ms)
after it first exceeds the tolerance, plus one joint-state period. Every transition is
kept in `events` (SafetyEvent: time, arm, state, reason, kind).

The controller's own events (`Controller.events`, ControllerEvent: time, arm, kind,
detail; arm 0 is the whole controller) do not change the state by themselves:

| kind         | detected when                                   | reaction                          |
|--------------|-------------------------------------------------|-----------------------------------|
| refused      | a master sample non-finite or non-orthonormal   | hold the last setpoint (a bad     |
|              | (same tick), a target rotation non-orthonormal, | sample also puts the arm in HOLD: |
|              | a non-finite jaw or a command the client        | `master_invalid`)                 |
|              | refuses; same tick                              |                                   |
| ik_failed    | the target is outside the workspace (nearer the | keep the last setpoint            |
|              | RCM than 45 mm, unreachable, beyond a joint     |                                   |
|              | limit) or the IK fails; same tick               |                                   |
| clamped      | gripper angle beyond the jaw limits; same tick  | jaw clamped into its limits       |
| rate_limited | a joint step beyond JOINT_VELOCITY_LIMITS * dt  | step clipped to the bound         |
|              | (controller.rate_limit); same tick              |                                   |
| link_budget  | master delay > 100 ms or jitter > 20 ms, on the | autonomy off (lambda 0): the      |
|              | sample that shows it (controller.link_budget)   | operator's target only            |
| link_ok      | within budget for 0.5 s                         | autonomy back                     |
| camera_stale | no new frame for 100 ms or 3 frozen/stale frames| autonomy off on every arm         |
| camera_ok    | live frames for 0.1 s                           | autonomy back                     |
| overrun      | a tick later than 2 x nominal (loop_timing)     | error event; steps still bounded  |
"""
from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field

from controller.alignment import ALIGN_TOLERANCE
from firmware_io.psm_bus import PsmHealth
from firmware_io.sigma7 import MasterHealth


class SupervisorState(enum.Enum):
    DISABLED = "DISABLED"
    HOMING = "HOMING"
    ALIGNING = "ALIGNING"
    ENABLED = "ENABLED"
    HOLD = "HOLD"
    FAULT = "FAULT"


# The members as module names for the tick: on Python 3.11 `SupervisorState.X` goes through
# EnumType.__getattr__ (a Python call per read), and the supervisor reads them every tick.
DISABLED, HOMING, ALIGNING, ENABLED, HOLD, FAULT = (
    SupervisorState.DISABLED, SupervisorState.HOMING, SupervisorState.ALIGNING, SupervisorState.ENABLED,
    SupervisorState.HOLD, SupervisorState.FAULT,
)


@dataclass(frozen=True)
class SafetyEvent:
    time: float
    arm: int
    state: SupervisorState
    reason: str
    kind: str


@dataclass(slots=True)
class ArmHealth:
    """What the supervisor reads each tick: the devices' own health snapshots and what the
    controller judged of the master's sample; the controller updates one instance in place."""

    master: MasterHealth = field(default_factory=MasterHealth)  # age, integrity rejects
    psm: PsmHealth = field(default_factory=PsmHealth)  # state, fault, ages, error counts
    master_valid: bool = True  # the newest sample is finite with an orthonormal rotation
    present: bool = False
    clutch: bool = False
    alignment: float = math.inf  # rad between master and tool (computed while ALIGNING)
    homed: bool = False  # a setpoint to hold exists


class ArmSupervisor:
    """The state machine of one arm; see the module docstring for the transitions."""

    def __init__(
        self,
        arm: int,
        watchdog: float = 0.030,
        heartbeat_timeout: float = 0.100,
        *,
        state_timeout: float = 0.100,
        align_tolerance: float = ALIGN_TOLERANCE,
        reject_limit: int = 3,
        reject_window: float = 0.100,
        send_error_ticks: int = 3,
    ) -> None:
        for name, value in (("watchdog", watchdog), ("heartbeat_timeout", heartbeat_timeout),
                            ("state_timeout", state_timeout), ("align_tolerance", align_tolerance),
                            ("reject_window", reject_window)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if send_error_ticks < 1 or reject_limit < 1:
            raise ValueError(f"send_error_ticks and reject_limit must be >= 1, got {send_error_ticks!r}, "
                             f"{reject_limit!r}")
        self.arm = arm
        self.watchdog, self.heartbeat_timeout, self.state_timeout = watchdog, heartbeat_timeout, state_timeout
        self.align_tolerance = align_tolerance
        self.reject_limit, self.reject_window, self.send_error_ticks = reject_limit, reject_window, send_error_ticks
        self.state = DISABLED
        self.events: list[SafetyEvent] = []
        self._rebase = False  # counters start from zero: anything counted before the first tick is new
        self._acknowledged = -math.inf  # FAULT frames received up to the last reset are acknowledged
        self._seen_rejects = self._seen_bus = self._seen_sends = 0  # the counters at the last tick
        self._rejects: deque[float] = deque(maxlen=reject_limit)  # times of the latest integrity rejects
        self._send_error_streak = 0

    def _go(self, now: float, state: SupervisorState, kind: str, reason: str) -> None:
        if state is not self.state:
            self.state = state
            self.events.append(SafetyEvent(now, self.arm, state, reason, kind))

    def fault(self, now: float, kind: str, reason: str) -> None:
        """Latch FAULT; only `reset` leaves it."""
        self._go(now, FAULT, kind, reason)

    def reset(self, now: float) -> None:
        """The operator's explicit acknowledgement of a fault: back to DISABLED, counters rebased,
        the FAULT frames received so far acknowledged."""
        self._go(now, DISABLED, "reset", "reset by operator")
        self._rebase, self._acknowledged = True, now
        self._rejects.clear()
        self._send_error_streak = 0

    def _counts(self, now: float, h: ArmHealth) -> int:
        """New bus errors since the last tick; notes new rejects and refused sends."""
        rejects, psm = h.master.integrity_rejects, h.psm
        bus, sends = psm.bus_errors, psm.send_errors
        if rejects == self._seen_rejects and bus == self._seen_bus and sends == self._seen_sends and not self._rebase:
            self._send_error_streak = 0  # nothing new: the usual tick
            return 0
        if self._rebase:
            self._seen_rejects, self._seen_bus, self._seen_sends, self._rebase = rejects, bus, sends, False
        # a reconnect restarts the decoder's counters: a smaller count is all new
        new_rejects = rejects - self._seen_rejects if rejects >= self._seen_rejects else rejects
        new_bus = bus - self._seen_bus if bus >= self._seen_bus else bus
        new_sends = sends - self._seen_sends if sends >= self._seen_sends else sends
        self._seen_rejects, self._seen_bus, self._seen_sends = rejects, bus, sends
        for _ in range(min(new_rejects, self.reject_limit)):
            self._rejects.append(now)
        self._send_error_streak = self._send_error_streak + 1 if new_sends else 0
        return new_bus

    def _fault_reason(self, h: ArmHealth, new_bus: int) -> tuple[str, str] | None:
        arm, psm = self.arm, h.psm
        if psm.fault_code is not None and psm.fault_time > self._acknowledged:
            return "psm_fault", f"PSM{arm} reported fault {psm.fault_code}"
        if new_bus:
            return "bus_error", f"PSM{arm} bus reported {new_bus} error frame(s)"
        if self._send_error_streak >= self.send_error_ticks:
            return "bus_off", f"PSM{arm} bus refused sends on {self._send_error_streak} ticks in a row (bus-off)"
        if self.state is DISABLED:  # not powered (FAULT never gets here): HOMING..HOLD below
            return None
        if psm.heartbeat_age > self.heartbeat_timeout:
            return "heartbeat_lost", f"PSM{arm} heartbeat missing for {psm.heartbeat_age * 1e3:.0f} ms"
        if psm.robot_state == "BOOT":
            return "psm_reboot", f"PSM{arm} heartbeat reports BOOT: the arm rebooted"
        if psm.robot_state != "ENABLED":
            return "psm_left_enabled", f"PSM{arm} heartbeat reports {psm.robot_state} instead of ENABLED"
        if psm.state_age > self.state_timeout:
            return "feedback_lost", f"PSM{arm} joint state missing for {psm.state_age * 1e3:.0f} ms"
        return None

    def evaluate(self, now: float, h: ArmHealth) -> SupervisorState:
        """The state for this tick, after the transitions of the module docstring."""
        new_bus = self._counts(now, h)
        state = self.state
        if state is FAULT:
            return state
        problem = self._fault_reason(h, new_bus)
        if problem is not None:
            self.fault(now, *problem)
        elif state is DISABLED:
            if h.psm.robot_state == "ENABLED" and h.psm.heartbeat_age <= self.heartbeat_timeout:
                self._go(now, HOMING, "arm_enabled", "arm enabled")
        elif state is HOMING:
            if h.homed:
                self._go(now, ALIGNING, "homed", "holding the measured joints")
        elif (age := h.master.age) > self.watchdog and (age != math.inf or state is not ALIGNING):
            self._go(now, HOLD, "master_silent", f"master stream silent for {age * 1e3:.0f} ms")
        elif not h.master_valid:
            self._go(now, HOLD, "master_invalid", "master sample non-finite or not a rotation")
        elif len(self._rejects) == self.reject_limit and now - self._rejects[0] <= self.reject_window:
            self._go(now, HOLD, "master_rejects", f"master decoder rejected {self.reject_limit} "
                     f"frames within {(now - self._rejects[0]) * 1e3:.0f} ms")
        elif state is HOLD:
            if not self._rejects or now - self._rejects[-1] > self.reject_window:
                self._go(now, ALIGNING, "master_back", "master stream fresh again")
        elif state is ENABLED:
            if h.clutch:
                self._go(now, ALIGNING, "clutch", "clutch pressed")
            elif not h.present:
                self._go(now, ALIGNING, "absent", "operator absent")
        elif h.present and not h.clutch and h.alignment <= self.align_tolerance:
            self._go(now, ENABLED, "engaged",
                     f"teleoperation engaged, master {math.degrees(h.alignment):.1f} deg from the tool")
        return self.state
