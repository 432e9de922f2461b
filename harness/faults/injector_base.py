"""The injector base class: what every fault kind does around a lock-step run.

An injector may reshape the scenario before the run (`prepare`: the endoscope's feed
faults), starts its fault on the first tick at or after `at` (`start`), may act around
every tick (`before_tick`, `after_tick`) and reports `onset`, the simulated time at
which the fault was really present (the first damaged byte on the socket, the knob
flipped, the first unreachable target), from which the detection latency is measured.
"""
from __future__ import annotations

from firmware_io.sigma7 import Sigma7State
from harness.faults.bus import BusProbe
from harness.faults.spec import FaultInjection
from harness.lockstep.rig import Rig
from harness.scenarios import Scenario


class Injector:
    """No fault; the base of every injector (see the module docstring)."""

    def __init__(self, spec: FaultInjection) -> None:
        self.spec, self.arm, self.at = spec, spec.arm, spec.at
        self.started = False
        self._onset: float | None = None
        self.probes: dict[int, BusProbe] = {}  # set by the fault run before the first tick

    @property
    def onset(self) -> float | None:
        return self._onset

    def prepare(self, scenario: Scenario) -> Scenario:
        return scenario

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if not self.started and now >= self.at:
            self.started = True
            self.start(now, rig)

    def start(self, now: float, rig: Rig) -> None:
        """Put the fault in; by default its onset is now."""
        self._onset = now

    def after_tick(self, now: float, rig: Rig) -> float | None:
        """Returns the time of an extra tick it ran (a loop overrun), else None."""
        return None
