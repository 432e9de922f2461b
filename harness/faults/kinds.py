"""Every fault kind and its injector; `build_injector` turns a fault file's `fault` into one.

The injectors live beside the part they act on: `master_faults` (the sigma.7 link),
`psm_faults` (the PSMs and their buses), `camera_faults` (the endoscope); the control
loop's own fault, an overrun, is here.
"""
from __future__ import annotations

from collections.abc import Callable

from firmware_io.sigma7 import Sigma7State
from harness.faults.camera_faults import CameraFeed, CameraStale
from harness.faults.injector_base import Injector
from harness.faults.master_faults import (
    MUTATIONS,
    LinkLatency,
    MasterMotion,
    Sigma7Disconnect,
    Sigma7WireFault,
)
from harness.faults.psm_faults import (
    BusFrames,
    ControllerBusOff,
    PsmKnob,
    PsmReboot,
    TrackingError,
)
from harness.faults.spec import FaultInjection
from harness.lockstep.rig import Rig


class LoopOverrun(Injector):
    """One loop iteration takes `period` s (params) instead of the nominal one: after the
    tick at `at` the rig runs one more tick, `period` later, with that period."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self._period = float(spec.params["period"])
        self._hands: dict[int, Sigma7State] = {}

    def start(self, now: float, rig: Rig) -> None:
        pass  # the overrun happens after this tick

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        super().before_tick(now, rig, hands)
        self._hands = hands

    def after_tick(self, now: float, rig: Rig) -> float | None:
        if not self.started or self._onset is not None:
            return None
        later = rig.clock.advance(self._period)
        rig.tick(later, self._period, self._hands)
        self._onset = later
        return later


_KINDS: dict[str, Callable[[FaultInjection], Injector]] = {
    **{kind: Sigma7WireFault for kind in MUTATIONS},
    "master_motion": MasterMotion,
    "sigma7_disconnect": Sigma7Disconnect,
    "link_latency": LinkLatency,
    "psm_knob": PsmKnob,
    "tracking_error": TrackingError,
    "psm_reboot": PsmReboot,
    "bus_frames": BusFrames,
    "controller_bus_off": ControllerBusOff,
    "camera_feed": CameraFeed,
    "camera_stale": CameraStale,
    "loop_overrun": LoopOverrun,
}
KINDS = tuple(sorted(_KINDS))


def build_injector(spec: FaultInjection) -> Injector:
    """The injector of `spec.kind`; ValueError naming the known kinds or a missing parameter."""
    if spec.kind not in _KINDS:
        raise ValueError(f"unknown fault kind {spec.kind!r}; known: {', '.join(KINDS)}")
    try:
        return _KINDS[spec.kind](spec)
    except KeyError as missing:
        raise ValueError(f"fault {spec.kind} needs the parameter {missing}") from None
