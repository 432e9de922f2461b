"""The whole system a bench file describes: teleoperation, endoscope, recogniser, C-IAC on PSM1.

`build_system` is the one place where the paper's controller is assembled, for the
lock-step rig, the dry run against `ciac-harness emulate` and the lab alike: the masters,
PSMs and teleoperation through `controller.assembly.build_controller`, then what the
optional sections add (controller.bench_sections):

- `camera`: a `CameraInput` on a `VideoCaptureSource` opened on `camera.source` with
  `camera.api` (or the caller's `frame_source`: the lock-step rig's delayed frames), with
  a `MarkerTracker` on the section's calibration;
- `recognition`: an `OnlineSurgemeClassifier` on the model file, with the EMA window and
  threshold (its rate must be the model's);
- `ciac`: `CiacAssistance` on PSM1 with T_psm_task = inv(T_camera_psm1) @ T_camera_task,
  the Beta confidence on the camera's markers or the linear ramp, and the surgeme from
  the caller's `surgemes` (ground truth, the experimenter's console) or the recogniser.

Marker tracking and the forward pass run behind workers (`controller.workers`): `vision`
and `recognition` say how (threads whose results count when ready, by default; the
lock-step rig passes `LOCKSTEP`). The workers' threads are joined when `resources` closes.
"""
from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack

import can
import numpy as np

from controller.assembly import build_controller
from controller.bench import BenchConfig, BenchError
from controller.device_registry import DeviceOpenError
from controller.bench_sections import API, T_camera_psm1, ciac_config
from controller.ciac import CiacBlender
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.controller import CameraInput, Controller
from controller.surgeme import SurgemeSource
from controller.vision import MarkerTracker
from controller.workers import WALL_CLOCK, Processing
from firmware_io.clock import Clock
from firmware_io.endoscope import FrameSource, VideoCaptureSource

__all__ = ["build_system", "psm1_assistance"]


def psm1_assistance(bench: BenchConfig, controller: Controller, surgemes: SurgemeSource) -> CiacAssistance:
    """C-IAC on PSM1 from the bench's ciac, task and camera sections, on `controller`'s PSM1 mapping."""
    settings = bench.ciac
    if settings.confidence == "beta":
        confidence = BetaConfidence(settings.beta_window, settings.beta_w1, settings.beta_w0, 1.0, 1.0,
                                    settings.lam_max)
    else:
        confidence = LinearRampConfidence(settings.ramp_duration, settings.lam_max)
    config = ciac_config(bench, controller.timing.nominal)
    T_psm_task = np.linalg.inv(T_camera_psm1(bench)) @ np.array(bench.task.T_camera_task, dtype=float)
    return CiacAssistance(CiacBlender(config, confidence), T_psm_task, surgemes, controller.links[1].mapping)


def _camera(bench: BenchConfig, clock: Clock, opened: ExitStack, frame_source: FrameSource | None) -> CameraInput:
    """The endoscope feed of the camera section (or the injected one) and its tracker."""
    camera = bench.camera
    if frame_source is None:
        try:
            frame_source = opened.enter_context(VideoCaptureSource(camera.source, clock, API[camera.api]))
        except ConnectionError as error:
            raise DeviceOpenError(f"camera: {error} (api {camera.api})") from None
    return CameraInput(frame_source, MarkerTracker(camera.camera_model()))


def _recogniser(bench: BenchConfig):
    """The online classifier of the recognition section; BenchError for a model that does not fit."""
    from controller.recognition.filters import PostConfig
    from controller.recognition.model import ModelFileError, load_model
    from controller.recognition.online import OnlineSurgemeClassifier

    section = bench.recognition
    try:
        model = load_model(section.model)
    except ModelFileError as error:
        raise BenchError(f"recognition.model: {error}") from None
    if abs(model.rate_hz - section.rate_hz) > 1e-9:
        raise BenchError(f"recognition.rate_hz: {section.rate_hz:g} Hz, but {section.model} samples at "
                         f"{model.rate_hz:g} Hz")
    return OnlineSurgemeClassifier(model, PostConfig(ema_window=section.ema_window, threshold=section.threshold))


def build_system(
    bench: BenchConfig,
    clock: Clock,
    resources: ExitStack | None = None,
    wrap_bus: Callable[[int, can.BusABC], can.BusABC] | None = None,
    frame_source: FrameSource | None = None,
    surgemes: SurgemeSource | None = None,
    vision: Processing = WALL_CLOCK,
    recognition: Processing = WALL_CLOCK,
) -> Controller:
    """Open every device of `bench` and return the controller of the whole system it describes.

    `wrap_bus` as in `build_controller`; `frame_source` replaces the camera section's
    VideoCaptureSource (the calibration still comes from the section); `surgemes` is C-IAC's
    surgeme source instead of the recogniser. Everything opened, and the workers' threads,
    belong to `resources` (closed with it) or, without it, to the process; all of it is
    closed again if a part fails. BenchError for a bench that cannot be built as asked
    (`ciac` with no surgeme source, an injected feed without a camera section, a model
    file that does not fit), DeviceOpenError for a device or camera that does not open.
    """
    if frame_source is not None and bench.camera is None:
        raise BenchError("camera: a frame source was given, but the bench has no camera section (its calibration)")
    if bench.ciac is not None and bench.recognition is None and surgemes is None:
        raise BenchError("ciac: C-IAC needs a surgeme source: a recognition section (or the caller's own source)")
    with ExitStack() as opened:
        # the slow parts (the model, torch, the camera) before the links open: no backlog piles up behind them
        recogniser = _recogniser(bench) if bench.recognition is not None else None
        camera = _camera(bench, clock, opened, frame_source) if bench.camera is not None else None
        controller = build_controller(bench, clock, opened, wrap_bus, vision, recognition)
        opened.callback(controller.close)
        controller.camera, controller.recogniser = camera, recogniser
        if bench.ciac is not None:
            source = surgemes if surgemes is not None else controller.recogniser
            controller.assistance[1] = psm1_assistance(bench, controller, source)
        owned = opened.pop_all()
    if resources is not None:
        resources.enter_context(owned)
    return controller
