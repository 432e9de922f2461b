"""The endoscope's link to the controller in a lock-step run: frames after a latency.

The rendered frame (captured at its own timestamp) reaches the controller's
`FrameSource` once the capture-to-controller latency has passed on the simulated clock,
like the video pipeline of the lab. `DelayedFrames` is that `FrameSource` (the rig builds
the controller on it: `Rig.frames`); `LockstepCamera` renders from the ground truth when a
frame is due and feeds it (with the scene's own occluders, such as the suture needle,
drawn into every frame), and hands each rendered frame to the run's Foxglove channels,
which record some as images; with `process` (the episode's default) it only plans each
frame on the tick and a worker process draws it and tracks its markers during the latency
(`harness.lockstep.camera_process`). `endoscope_model` is the calibration both the
rendering and the bench's camera section use.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, replace
from typing import TYPE_CHECKING

from firmware_io.endoscope import CameraModel, Frame, NewestFrame
from harness.emulators.endoscope import EmulatedEndoscope, Occluder, RenderedFrame, SceneOccluder, ScenePoses
from harness.emulators.endoscope_faults import FaultyEndoscope
from harness.emulators.latency import DelayLine, LinkImpairment
from harness.lockstep.camera_process import STAND_IN, CameraWorker, can_start
from harness.recording import Recorder

if TYPE_CHECKING:
    from harness.foxglove_channels import RunChannels
    from harness.lockstep.rig import Rig
    from harness.lockstep.settings import EndoscopeSettings, ScenarioBase


def endoscope_model(settings: EndoscopeSettings) -> CameraModel:
    """The endoscope's calibration: the default optics at the scenario's resolution."""
    model = CameraModel()
    if (settings.width, settings.height) != (model.width, model.height):
        model = model.scaled(settings.width, settings.height)
    return model


def scenario_endoscope(scenario: ScenarioBase, seed: int) -> FaultyEndoscope:
    """The scenario's emulated endoscope with its feed faults, its sensor noise seeded by `seed`;
    the lock-step camera and the wall-clock emulate both render through it."""
    settings = scenario.endoscope
    config = settings.camera.model_copy(update={"seed": seed})
    return FaultyEndoscope(EmulatedEndoscope(endoscope_model(settings), scenario.scene.T_world_camera, config),
                           settings.faults)


class DelayedFrames:
    """Frames pushed at capture time, readable `impairment.delay` later (drops and jitter too)."""

    def __init__(self, impairment: LinkImpairment, seed: int = 0) -> None:
        self._line: DelayLine[Frame] = DelayLine(impairment, seed=seed)
        self._newest = NewestFrame()

    def push(self, now: float, frame: Frame) -> bool:
        """Send `frame`; whether the link kept it (a lossy feed drops some)."""
        dropped = self._line.dropped
        self._line.push(now, frame)
        return self._line.dropped == dropped

    def pump(self, now: float) -> None:
        for frame in self._line.pop_due(now):
            self._newest.offer(frame)

    def read(self) -> Frame | None:
        return self._newest.take()


class LockstepCamera:
    """The endoscope in a lock-step run: renders when a frame is due, delivers it late on
    the rig's `frames` (the controller's feed, when its controller reads the camera: C-IAC)
    and to the recording. With `process` and a controller that reads it, the drawing and
    the controller's marker tracking run in a worker process during the latency
    (`camera_process`: the same results; inline in a daemonic process), yielding its core to
    the world's step thread when the rig has one; the rig's `close` stops it."""

    def __init__(self, scenario: ScenarioBase, rig: Rig, seed: int, recorder: Recorder | None = None,
                 occluders: Sequence[Occluder | SceneOccluder] = (), channels: RunChannels | None = None,
                 process: bool = False) -> None:
        if not scenario.endoscope.enabled:
            raise ValueError(f"scenario {scenario.name}: the endoscope is not enabled")
        self.endoscope = scenario_endoscope(scenario, seed)
        self.link = rig.frames
        self.scene = scenario.scene
        self.rig = rig
        self.recorder = recorder
        self.occluders = tuple(occluders)
        self.channels = channels  # records the rendered frames as images at its own rate
        self.worker: CameraWorker | None = None
        if process and self.link is not None and can_start():
            camera = rig.controller.camera
            self.worker = CameraWorker(scenario, seed, camera.tracker, scenario.period, idle=rig.world.steps_beside)
            rig.resources.callback(self.worker.close)
            rig.controller.camera = replace(camera, tracker=self.worker)

    def step(self, now: float) -> None:
        """Render the frame due at `now` (if any) and deliver what the latency lets through."""
        if self.endoscope.due(now):
            rig = self.rig
            poses = ScenePoses.of_tools(self.scene, rig.T_world_tip(1), rig.T_world_tip(2))
            if self.worker is None:
                rendered = self.endoscope.capture(now, poses, self.occluders)
                if rendered.frame is not None and self.link is not None:
                    self.link.push(now, rendered.frame)
            else:
                rendered = self._submit(now, poses)
            if rendered is not None:
                if self.channels is not None and rendered.frame is not None:
                    self.channels.frame(now, rendered.frame)
                if self.recorder is not None:
                    self.recorder.message("/endoscope/truth", now, asdict(rendered.truth))
        if self.link is not None:
            self.link.pump(now)

    def _submit(self, now: float, poses: ScenePoses) -> RenderedFrame | None:
        """Plan the frame here, put its stand-in on the link, have the worker draw (and track) it;
        the drawn frame only when the recording needs it."""
        plan = self.endoscope.plan(now)
        delivered = plan.delivers and self.link.push(now, Frame(STAND_IN, plan.timestamp, plan.sequence))
        wait = self.recorder is not None or self.channels is not None
        return self.worker.submit(now, plan, poses, self.occluders, delivered, wait)
