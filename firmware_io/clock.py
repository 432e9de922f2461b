"""Injected time: the controller and the links never read the wall clock themselves.

As in ros2_control, code that needs time is handed a `Clock` (or `now` directly).
`MonotonicClock` serves dry runs and the lab; `SimulatedClock` is advanced by the
lock-step harness (harness.lockstep), so a scenario is lock-step and reproducible.
"""
from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """A source of time in seconds. Only differences between readings mean anything."""

    def now(self) -> float: ...


class MonotonicClock:
    """The host's monotonic clock, zeroed at construction (dry runs and the lab)."""

    def __init__(self) -> None:
        self._origin = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._origin


class SimulatedClock:
    """Simulated time, advanced only by whoever owns the loop (the lock-step episode loop).

    Time is kept as an integer count of nanoseconds so that 1 kHz steps accumulate
    without floating-point drift and two runs of a scenario agree bit for bit.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._ns = round(start * 1e9)
        self._now = self._ns / 1e9  # kept: the tick reads the clock a dozen times between advances

    def now(self) -> float:
        return self._now

    @property
    def now_ns(self) -> int:
        return self._ns

    def advance(self, period: float) -> float:
        """Move time forward by `period` seconds (must be positive); returns the new time."""
        step = round(period * 1e9)
        if step <= 0:
            raise ValueError(f"simulated time only moves forward; got period {period!r} s")
        self._ns += step
        self._now = self._ns / 1e9
        return self._now
