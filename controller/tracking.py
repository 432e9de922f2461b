"""Tracking error between the setpoint sent and the joints measured: the dVRK's PID check.

The dVRK faults an arm whose measured joints leave the setpoint by more than 0.5 rad
(outer yaw, pitch), 0.05 m (insertion) or 0.6 rad (roll, wrist): a blocked arm, a
broken cable, a servo that stopped. The PSM firmware checks this itself; the controller
checks it again on what it sent and what it reads, so a firmware that does not (or a
bus that lies) still ends in FAULT. The servo lags its setpoint by a few ms and the
rate limiter keeps setpoints within millimetres of each other, so the error must stay
beyond the tolerance for `persistence` s (5 ms) before it counts: a fault is reported
at most `persistence` + one joint-state period after the error first exceeds the bound.
"""
from __future__ import annotations

import math

from controller._servo_math import first_excess
from firmware_io.psm_limits import JOINT_NAMES, TRACKING_TOLERANCE

_TOLERANCE = tuple(TRACKING_TOLERANCE.tolist())


class TrackingMonitor:
    """Per arm: feed (now, setpoint, measured) each tick; a fault sentence once it persists."""

    def __init__(self, persistence: float = 0.005, tolerance: tuple[float, ...] = _TOLERANCE) -> None:
        if not (math.isfinite(persistence) and persistence >= 0):
            raise ValueError(f"persistence must be a finite number of seconds >= 0, got {persistence!r}")
        self.persistence = persistence
        self.tolerance = tuple(tolerance)
        self._since: float | None = None

    def reset(self) -> None:
        self._since = None

    def check(self, now: float, setpoint: list[float], measured: list[float]) -> str | None:
        """None while tracking is fine (or the excess is younger than `persistence`)."""
        excess = first_excess(setpoint, measured, self.tolerance)
        if excess is None:
            self._since = None
            return None
        if self._since is None:
            self._since = now
        if now - self._since < self.persistence:
            return None
        i, error = excess
        unit, tol = "m" if i == 2 else "rad", self.tolerance[i]
        return (f"{JOINT_NAMES[i]} tracking error {error:.3f} {unit} beyond {tol:g} {unit} "
                f"for {(now - self._since) * 1e3:.0f} ms")
