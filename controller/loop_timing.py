"""Control-loop overruns: a tick that came later than twice the nominal period.

The watchdogs and the rate limiter assume the loop runs at its nominal rate (1 kHz).
A late tick is not itself unsafe (the supervisor judges ages in the injected clock's
time, and the rate limiter never lets a step grow beyond two nominal periods), but it
is an error a researcher must see: it means the machine could not keep up. A tick
overruns when the period passed to `update()`, or the clock time since the previous
tick, exceeds `factor` (2) times `nominal`; consecutive late ticks are one episode and
give one event, reported on the first late tick (the bound: the tick that is late).
"""
from __future__ import annotations

import math


class LoopTiming:
    """Counts overruns; `tick` returns the late period when an overrun episode begins."""

    def __init__(self, nominal: float = 0.001, factor: float = 2.0) -> None:
        if not (math.isfinite(nominal) and nominal > 0 and math.isfinite(factor) and factor > 1):
            raise ValueError(f"need a finite nominal period > 0 and a factor > 1, got {nominal!r}, {factor!r}")
        self.nominal, self.factor = nominal, factor
        self.limit = nominal * factor
        self.overruns = 0  # late ticks
        self.worst = 0.0  # s, the longest period seen
        self._last: float | None = None
        self._late = False

    def tick(self, now: float, period: float) -> float | None:
        """The late period if this tick starts an overrun episode, else None."""
        elapsed = period if self._last is None else max(period, now - self._last)
        self._last = now
        if not elapsed > self.limit:
            self._late = False
            return None
        self.overruns += 1
        self.worst = max(self.worst, elapsed)
        started, self._late = not self._late, True
        return elapsed if started else None
