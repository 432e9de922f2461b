"""Joint velocity bound on the commands: no setpoint further from the last than the arm may move.

Teleoperation increments are small (a hand at 1 m/s, scaled by 0.3, moves a tool tip
0.15 m from the RCM by about 2 rad/s), so a larger step means a bad input (a jump of the
master, a blend switching targets, an IK branch flip), not an intention. Each joint's
step per tick is clipped to `JOINT_VELOCITY_LIMITS * dt`, with dt = min(period,
`max_dt_factor` * nominal): after a loop overrun the bound grows with the time that
passed, but never beyond two nominal periods, so a stalled loop cannot license a jump.

The bounds are the dVRK PSM's joint-trajectory maxima (sawIntuitiveResearchKit): 180
deg/s outer yaw and pitch, 0.2 m/s insertion, 3 x 360 deg/s roll, wrist and jaw. At
1 kHz: 3.1 mrad, 0.2 mm and 18.8 mrad per tick.
"""
from __future__ import annotations

import math

from controller._servo_math import clip_steps

#: rad/s (m/s for insertion) per joint: yaw, pitch, insertion, roll, wrist pitch, wrist yaw
JOINT_VELOCITY_LIMITS: tuple[float, ...] = (math.pi, math.pi, 0.2, 6 * math.pi, 6 * math.pi, 6 * math.pi)
#: rad/s of the jaw
JAW_VELOCITY_LIMIT = 6 * math.pi


class RateLimiter:
    """Clips each joint's step from the previous command; one per arm."""

    def __init__(self, nominal_period: float = 0.001, max_dt_factor: float = 2.0,
                 limits: tuple[float, ...] = JOINT_VELOCITY_LIMITS, jaw_limit: float = JAW_VELOCITY_LIMIT) -> None:
        if not (math.isfinite(nominal_period) and nominal_period > 0):
            raise ValueError(f"nominal_period must be a finite number of seconds > 0, got {nominal_period!r}")
        if len(limits) != 6 or not all(math.isfinite(v) and v > 0 for v in (*limits, jaw_limit)):
            raise ValueError("limits need 6 finite joint velocities > 0 and a finite jaw velocity > 0")
        self.nominal_period = nominal_period
        self.max_dt = max_dt_factor * nominal_period
        self.limits = tuple(limits) + (jaw_limit,)

    def bound(self, period: float) -> float:
        """The dt the step bound is computed with for a tick of `period` s."""
        dt = 0.0 if 0.0 > period else period  # min(max(period, 0.0), max_dt), spelled out: once a tick
        return self.max_dt if self.max_dt < dt else dt

    def limit(self, previous: list[float], wanted: list[float], period: float) -> tuple[list[float], int | None]:
        """(command, joint of the largest clipped excess or None): `wanted` (6 joints + jaw)
        moved at most its bound from `previous`. The jaw is clipped too but not reported:
        after engagement it catches up with the gripper, as on the dVRK. Plain floats."""
        return clip_steps(previous, wanted, self.limits, self.bound(period))
