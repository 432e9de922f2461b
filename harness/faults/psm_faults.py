"""Faults of the PSMs and their joint buses: the emulator's knobs, a power cycle, frames
on the bus from the probe node, and the controller's own node going bus-off.

The controller's CAN node is reached as `PsmClient._bus` (a private attribute of the
lead's client) to shut it down for a bus-off; the rest is public.
"""
from __future__ import annotations

import numpy as np

from firmware_io.psm_bus import PsmNotReady
from firmware_io.psm_limits import TRACKING_TOLERANCE
from firmware_io.sigma7 import Sigma7State
from harness.faults.injector_base import Injector
from harness.faults.spec import FaultInjection
from harness.lockstep.rig import Rig


class PsmKnob(Injector):
    """The emulator's `PsmFaultKnobs` set at `at` (params: the knobs' fields and values)."""

    def _set_knobs(self, rig: Rig) -> None:
        faults = rig.emulated_psms[self.arm].faults
        for name, value in self.spec.params.items():
            setattr(faults, name, value)  # validated by the knobs' own model

    def start(self, now: float, rig: Rig) -> None:
        self._set_knobs(rig)
        self._onset = now


class TrackingError(PsmKnob):
    """A following offset (params: following_offset, per bus joint). The onset is the first
    tick the measured joints, as the controller received them, are further from the last
    setpoint heard on the wire than the dVRK tolerance on some joint."""

    def start(self, now: float, rig: Rig) -> None:
        self._set_knobs(rig)

    def after_tick(self, now: float, rig: Rig) -> float | None:
        setpoint = self.probes[self.arm].last_setpoint
        if self.started and self._onset is None and setpoint is not None:
            try:
                measured = rig.psm_clients[self.arm].measured_js().position
            except PsmNotReady:
                return None
            if (np.abs(np.asarray(setpoint[:6]) - measured) > TRACKING_TOLERANCE).any():
                self._onset = now
        return None


class PsmReboot(Injector):
    """The PSM is power-cycled at `at`."""

    def start(self, now: float, rig: Rig) -> None:
        rig.emulated_psms[self.arm].reboot(now)
        self._onset = now


class BusFrames(Injector):
    """Frames the probe node puts on the arm's bus: `error_frames` error frames (one a
    tick) and/or a `command` (ESTOP: the firmware faults and sends its own FAULT frame);
    with `then_silent` the PSM node transmits nothing after its error frames (bus-off)."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self._left = int(spec.params.get("error_frames", 0))
        self._command = spec.params.get("command")
        self._then_silent = bool(spec.params.get("then_silent", False))

    def start(self, now: float, rig: Rig) -> None:
        self._onset = now
        if self._command is not None:
            self.probes[self.arm].send_command(self._command)

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        super().before_tick(now, rig, hands)
        if not self.started or self._left <= 0:
            return
        self.probes[self.arm].send_error_frame()
        self._left -= 1
        if self._left == 0 and self._then_silent:
            faults = rig.emulated_psms[self.arm].faults
            faults.stop_heartbeat = faults.drop_feedback = True


class ControllerBusOff(Injector):
    """The controller's own CAN node goes bus-off at `at`: python-can refuses every send
    and receive on it (its bus is shut down, as a driver takes a bus-off node off)."""

    def start(self, now: float, rig: Rig) -> None:
        rig.psm_clients[self.arm]._bus.shutdown()
        self._onset = now
