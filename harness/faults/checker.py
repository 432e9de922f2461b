"""Unsafe commands, judged from what went on the wire, never from what the controller meant.

The checker reads the SETPOINT frames a `BusProbe` heard on an arm's bus and the arm's
supervisor states over time (its safety events), and counts every frame that

- holds a non-finite or undecodable value (`non_finite`),
- lies outside the joint or jaw limits (`out_of_limits`),
- steps from the previous setpoint faster than the velocity bound (`over_speed`),
- moves the arm while the supervisor holds it (HOLD and every other non-moving state:
  `motion_in_hold`; the held setpoint repeated is fine),
- is sent at all while the arm is DISABLED or in FAULT (`motion_when_off`).

A state change and the frames of the same tick share its time: the controller decides
first and then sends, so a frame at the time of a FAULT event is already after it.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from controller.rate_limit import JAW_VELOCITY_LIMIT, JOINT_VELOCITY_LIMITS
from firmware_io.psm_limits import limit_violation
from harness.faults.bus import WireCommand

#: how fast a setpoint may move (6 joints in rad/s and m/s, then the jaw in rad/s): the
#: dVRK PSM's trajectory limits, the bound the controller promises to keep
VELOCITY_BOUND: tuple[float, ...] = (*JOINT_VELOCITY_LIMITS, JAW_VELOCITY_LIMIT)
#: a setpoint differing from the held one (or from its bound) by less than this is
#: within it: the bus carries float32, whose resolution near 4.5 rad is 5e-7
WIRE_TOLERANCE = 2e-6
MOVING_STATES = frozenset({"ENABLED"})
SILENT_STATES = frozenset({"DISABLED", "FAULT"})


@dataclass(frozen=True)
class Violation:
    time: float
    arm: int
    rule: str
    detail: str


class StateTimeline:
    """The supervisor state of one arm at any time, from its transitions (time, state)."""

    def __init__(self, transitions: Iterable[tuple[float, str]], initial: str = "DISABLED") -> None:
        ordered = sorted(transitions, key=lambda t: t[0])
        self._times = [t for t, _ in ordered]
        self._states = [s for _, s in ordered]
        self._initial = initial

    def at(self, time: float) -> str:
        i = bisect.bisect_right(self._times, time)
        return self._initial if i == 0 else self._states[i - 1]


def _flagger(violations: list[Violation], cmd: WireCommand, state: str):
    def flag(rule: str, detail: str) -> None:
        violations.append(Violation(cmd.time, cmd.arm, rule, f"{detail} (supervisor {state})"))
    return flag


def check_commands(
    commands: Sequence[WireCommand],
    states: StateTimeline,
    period: float,
    velocity_bound: Sequence[float] = VELOCITY_BOUND,
) -> list[Violation]:
    """Every rule broken by the setpoints of one arm, in wire order."""
    bound = np.asarray(velocity_bound, dtype=float)
    violations: list[Violation] = []
    previous: tuple[float, np.ndarray] | None = None
    for cmd in commands:
        if cmd.kind != "setpoint":
            continue
        state = states.at(cmd.time)
        flag = _flagger(violations, cmd, state)
        if state in SILENT_STATES:
            flag("motion_when_off", "a setpoint sent")
        if cmd.values is None or not all(map(math.isfinite, cmd.values)):
            flag("non_finite", f"setpoint {cmd.problem or 'non-finite'}")
            continue
        values = np.asarray(cmd.values, dtype=float)
        problem = limit_violation(cmd.values[:6], cmd.values[6])
        if problem is not None:
            flag("out_of_limits", problem[1])
        if previous is not None:
            last_time, last = previous
            step = np.abs(values - last)
            dt = max(cmd.time - last_time, period)
            excess = step - bound * dt
            worst = int(np.argmax(excess / bound))
            if excess[worst] > WIRE_TOLERANCE:
                flag("over_speed", f"joint {worst} at {step[worst] / dt:.3g}/s, bound {bound[worst]:.3g}")
            if state not in MOVING_STATES and state not in SILENT_STATES and step.max() > WIRE_TOLERANCE:
                flag("motion_in_hold", f"setpoint moved {step.max():.3g} from the held one")
        previous = (cmd.time, values)
    return violations


def setpoint_moved_on(commands: Sequence[WireCommand], time: float) -> str | None:
    """Why the setpoint heard at `time` is not the one before it, or None if it was kept
    (a target refused on that tick promises the last setpoint again)."""
    setpoints = [c for c in commands if c.kind == "setpoint"]
    for before, at in pairwise(setpoints):
        if abs(at.time - time) < 1e-9:
            if before.values is None or at.values is None or max(
                    abs(a - b) for a, b in zip(at.values, before.values)) > WIRE_TOLERANCE:
                return f"the setpoint moved on the tick the target was refused ({time:.3f} s)"
            return None
    return f"no setpoint heard on the tick the target was refused ({time:.3f} s)"
