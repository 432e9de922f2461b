"""Faults of the endoscope: its own feed faults and occluders (composed into the
scenario), and frames that reach the controller late (a wrapper on its frame source)."""
from __future__ import annotations

import math

from firmware_io.clock import Clock
from firmware_io.endoscope import Frame, FrameSource, NewestFrame
from harness.emulators.endoscope_faults import CoverTarget, FeedFault
from harness.emulators.latency import DelayLine, LinkImpairment
from harness.faults.injector_base import Injector
from harness.faults.spec import FaultInjection
from harness.lockstep.rig import Rig
from harness.scenarios import Scenario


class CameraFeed(Injector):
    """The endoscope's feed faults from `at`: params `kind` drop or freeze, or cover with
    `targets` (board, keydot), `fraction` and `duration`."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self._kind = spec.params["kind"]

    def prepare(self, scenario: Scenario) -> Scenario:
        p, faults = self.spec.params, scenario.endoscope.faults
        if self._kind == "cover":
            covers = [CoverTarget(start=self.at, end=self.at + p.get("duration", math.inf), target=target,
                                  fraction=p.get("fraction", 1.0)) for target in p.get("targets", ["board"])]
            faults = faults.model_copy(update={"occluders": [*faults.occluders, *covers]})
        else:
            faults = faults.model_copy(update={"feed": [*faults.feed, FeedFault(kind=self._kind, start=self.at)]})
        return scenario.model_copy(update={"endoscope": scenario.endoscope.model_copy(update={"faults": faults})})


class LateFrames:
    """A `FrameSource` in front of the controller's: frames from `start` on arrive `delay` late."""

    def __init__(self, inner: FrameSource, clock: Clock, start: float, delay: float) -> None:
        self.inner, self.clock, self.start = inner, clock, start
        self._line: DelayLine[Frame] = DelayLine(LinkImpairment(delay=delay))
        self._newest = NewestFrame()

    def read(self) -> Frame | None:
        now = self.clock.now()
        frame = self.inner.read()
        if frame is not None:
            if now < self.start:
                self._newest.offer(frame)
            else:
                self._line.push(now, frame)
        for due in self._line.pop_due(now):
            self._newest.offer(due)
        return self._newest.take()


class CameraStale(Injector):
    """Frames reach the controller `delay` s (params) after capture from `at` on."""

    def __init__(self, spec: FaultInjection) -> None:
        super().__init__(spec)
        self._delay = float(spec.params["delay"])

    def start(self, now: float, rig: Rig) -> None:
        camera = rig.controller.camera
        if camera is None:
            raise ValueError("camera_stale needs a base scenario with the endoscope enabled")
        camera.source = LateFrames(camera.source, rig.clock, now, self._delay)
        self._onset = now
