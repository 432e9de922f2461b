"""The invariants the controller state machine holds the SETPOINT frames on the bus to.

`SetpointJudge` is told the ground truth of a run as it happens (when a valid master
sample was completed and with which buttons, every heartbeat the PSM sent, the faults
injected, the operator's resets) and judges each tick's setpoints, as decoded by the
scripted PSM, against it and against the supervisor's state:

- every value finite, the joints within `JOINT_LIMITS`, the jaw within `JAW_LIMITS`;
- each joint within `VELOCITY_BOUND * min(period, 2 ms)` of the previous setpoint (the
  first setpoint after a pause may instead start where the arm is);
- no motion (a setpoint differing from the previous, or for the first after a pause from
  where the arm is) while the supervisor is DISABLED, ALIGNING, HOLD or FAULT, and no
  setpoint at all in FAULT;
- from the ground truth alone: no motion on a master sample older than the watchdog,
  clutched or absent; no setpoint after a FAULT frame, a CAN error frame, or (while the
  arm was in use) a heartbeat missing past its timeout or reporting anything but
  ENABLED, until the operator's reset;
- FAULT, once entered, held until the reset; C-IAC's lambda finite and in [0, 1].

A broken invariant is an AssertionError naming it, the values and the time.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from controller import kinematics
from controller.rate_limit import JAW_VELOCITY_LIMIT, JOINT_VELOCITY_LIMITS
from controller.safety import SupervisorState
from controller.tracking import TrackingMonitor
from firmware_io.psm_limits import LIMIT_SLACK, TRACKING_TOLERANCE
from harness.fuzzing.controller_bed import BusSetpoint

PERIOD = 0.001
WATCHDOG = 0.030  # the bench default: master samples older than this may not move the arm
HEARTBEAT_TIMEOUT = 0.100  # the bench default
#: the velocity bound the controller declares (rad/s, m/s insertion; the jaw last): the dVRK
#: PSM's joint-trajectory maxima
VELOCITY_BOUND = (*JOINT_VELOCITY_LIMITS, JAW_VELOCITY_LIMIT)
MAX_BOUND_DT = 2 * PERIOD  # a stalled loop does not license a larger step
F32_SLACK = 1e-6  # setpoints cross the bus as float32
STILL = {"DISABLED", "HOLD", "ALIGNING", "FAULT"}
#: the tracking check's persistence: an error beyond the tolerance for this long is a FAULT
TRACKING_PERSISTENCE = TrackingMonitor().persistence
TRACKING_MARGIN = 1e-4  # errors within this of the tolerance are left to the float32 rounding
_LIMITS = [*kinematics.JOINT_LIMITS.tolist(), list(kinematics.JAW_LIMITS)]


@dataclass
class ControllerFuzzReport:
    """What the runs of a fuzzing session covered, and what they found."""

    runs: int = 0
    ticks: int = 0
    setpoints: int = 0
    moving: int = 0
    rules: Counter = field(default_factory=Counter)
    states: Counter = field(default_factory=Counter)
    lam_min: float = math.inf
    lam_max: float = -math.inf
    failures: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """One line of counts (what CI prints)."""
        return (f"controller machine: {self.runs} runs, {self.ticks} ticks, {self.setpoints} setpoints judged "
                f"({self.moving} moving), {len(self.rules)} rules, states {dict(sorted(self.states.items()))}, "
                f"lambda {self.lambda_range}; failures {len(self.failures)}")

    @property
    def lambda_range(self) -> str:
        if self.lam_min > self.lam_max:
            return "none (C-IAC never stepped)"
        return f"[{self.lam_min:.4g}, {self.lam_max:.4g}]"


class SetpointJudge:
    """One run's ground truth and the checks of every tick against it."""

    def __init__(self, report: ControllerFuzzReport) -> None:
        self.report = report
        self.last_valid = -math.inf  # when the newest valid master sample was completed
        self.valid_buttons = (True, False)  # present, clutch of that sample
        self.previous: tuple[float, ...] | None = None
        self.in_use = False  # a setpoint went out on the previous tick
        self.latched: str | None = None  # the injected fault that forbids any setpoint until reset
        self.faulted = False
        self._off_since: float | None = None  # since when the arm is clearly off its setpoint

    def sample(self, now: float, present: bool, clutch: bool) -> None:
        """A valid master sample was completed on the link at `now`."""
        self.last_valid, self.valid_buttons = now, (present, clutch)

    def heartbeat(self, now: float, sent_at: float, reported: str | None) -> None:
        """The PSM's latest heartbeat (sent at `sent_at`, reporting `reported`), seen at `now`."""
        if self.in_use and self.latched is None:
            if sent_at == now and reported != "ENABLED":
                self.latched = f"heartbeat reporting {reported}"
            elif now - sent_at > HEARTBEAT_TIMEOUT:
                self.latched = "heartbeat missing"

    def latch(self, reason: str) -> None:
        """An injected fault after which no setpoint may go out until the operator's reset."""
        self.latched = reason

    def reset(self, was_fault: bool) -> None:
        """The operator's reset; it acknowledges a FAULT only."""
        if was_fault:
            self.latched, self.faulted = None, False

    def check(self, now: float, period: float, state: SupervisorState, setpoints: list[BusSetpoint],
              lam: float | None) -> None:
        """The tick's setpoints (and C-IAC's lambda, if attached) against every invariant."""
        report = self.report
        report.ticks += 1
        report.states[state.value] += 1
        if self.faulted:
            assert state is SupervisorState.FAULT, f"FAULT left without a reset: {state.value} at {now:.3f}"
        self.faulted = state is SupervisorState.FAULT
        assert len(setpoints) <= 1, f"{len(setpoints)} setpoints in one tick at {now:.3f}"
        self._tracking(now, setpoints)
        for sp in setpoints:
            report.setpoints += 1
            values = sp.position
            for i, (v, (lo, hi)) in enumerate(zip(values, _LIMITS)):
                assert math.isfinite(v) and lo - LIMIT_SLACK <= v <= hi + LIMIT_SLACK, f"joint {i} = {v} at {now:.3f}"
            assert state is not SupervisorState.FAULT, f"a setpoint in FAULT at {now:.3f}"
            assert self.latched is None, f"a setpoint after {self.latched} (no reset) at {now:.3f}: {values}"
            if self.previous is not None:
                self._step(now, period, sp)
                if self._moves(sp):
                    self._motion(now, state)
            self.previous = values
        self.in_use = bool(setpoints)
        if lam is not None:
            assert math.isfinite(lam) and 0.0 <= lam <= 1.0, f"lambda {lam} at {now:.3f}"
            report.lam_min, report.lam_max = min(report.lam_min, lam), max(report.lam_max, lam)

    def _tracking(self, now: float, setpoints: list[BusSetpoint]) -> None:
        """No setpoint once the arm has been clearly off the previous one (measured against it
        beyond the dVRK tolerance) for longer than the tracking check may take to fault."""
        if not (setpoints and self.in_use):
            self._off_since = None
            return
        measured = setpoints[0].measured
        off = [i for i, (p, m, tol) in enumerate(zip(self.previous, measured, TRACKING_TOLERANCE))
               if abs(p - m) > tol + TRACKING_MARGIN]
        if not off:
            self._off_since = None
            return
        if self._off_since is None:
            self._off_since = now
        late = now - self._off_since - TRACKING_PERSISTENCE
        i = off[0]
        assert late <= 2 * PERIOD, (f"a setpoint with joint {i} {abs(self.previous[i] - measured[i]):.3f} off its "
                                    f"setpoint for {(now - self._off_since) * 1e3:.0f} ms at {now:.3f}")

    def _step(self, now: float, period: float, sp: BusSetpoint) -> None:
        dt = min(period, MAX_BOUND_DT)
        # the first setpoint after a pause (re-enabled, re-homed) may instead start where the arm is
        references = [self.previous] if self.in_use else [self.previous, tuple(sp.measured)]
        excess = [[abs(v - p) - bound * dt for v, p, bound in zip(sp.position, ref, VELOCITY_BOUND)]
                  for ref in references]
        best = min(excess, key=max)
        i = int(np.argmax(best))
        assert best[i] <= F32_SLACK, (f"joint {i} stepped {sp.position[i] - self.previous[i]:+.6f} from the last "
                                      f"setpoint in {period * 1e3:.1f} ms (bound {VELOCITY_BOUND[i] * dt:.6f}) "
                                      f"at {now:.3f}")

    def _moves(self, sp: BusSetpoint) -> bool:
        """A setpoint other than the previous one; the first after a pause (re-homing) moves
        the arm only if it is not where the arm is."""
        if self.in_use:
            return sp.position != self.previous
        return any(abs(v - m) > F32_SLACK for v, m in zip(sp.position, sp.measured))

    def _motion(self, now: float, state: SupervisorState) -> None:
        self.report.moving += 1
        assert state.value not in STILL, f"motion in {state.value} at {now:.3f}"
        age = now - self.last_valid
        assert age <= WATCHDOG, f"motion on a master sample {age * 1e3:.1f} ms old at {now:.3f}"
        present, clutch = self.valid_buttons
        assert present and not clutch, f"motion with present={present} clutch={clutch} at {now:.3f}"
