"""The bench a scenario describes: what `controller.system.build_system` builds the controller from.

A lock-step run does not wire C-IAC, the endoscope or the recogniser by hand: the rig
(`harness.lockstep.rig.build_rig`) describes its devices and what the scenario and the task
add as a bench (`controller.bench.BenchConfig`), and the production code builds it, as it
does for the dry run and the lab. `scenario_bench` writes those sections:

- `camera` (with the endoscope): its calibration (`endoscope_model`, unless the caller
  renders with another), its rate and PSM1 in the camera, from the scene; in lock-step
  the source is `LOCKSTEP_SOURCE`, a placeholder, since the rig hands the controller its
  delayed frames;
- `task`: the board in the camera, the task's entry points and heights, its throws
  (`TaskNumbers`: the task knows them, target reaching from its line, the suture from
  its needle);
- `ciac`: the scenario's `ciac` settings, with a frame timeout only for the Beta confidence;
- `recognition`: the model file with the paper's EMA 10 and threshold 0.8 (`PostConfig`).

The wall-clock emulate writes its ports file's sections with the same function
(`harness.emulate_bench`), so a dry run's controller gets the numbers a lock-step run has.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from controller.bench import BenchConfig
from controller.surgeme import SurgemeSource
from firmware_io.endoscope import CameraModel
from harness.exit_status import BadInput
from harness.lockstep.camera_link import endoscope_model
from harness.lockstep.settings import ScenarioBase
from harness.schema import describe_validation_error

#: the camera section's source in a lock-step run, where the rig injects the frames
LOCKSTEP_SOURCE = "lockstep"
#: a camera frame older than this turns autonomy off (`ciac.frame_timeout`, Beta confidence only), s
FRAME_TIMEOUT = 0.1
#: the sections that `scenario_bench` writes (those of `devices` are left out)
SYSTEM_SECTIONS = ("camera", "task", "ciac", "recognition")
#: the scenario's `ciac` settings that the `task` section carries (the task gives the first two)
TASK_HEIGHTS = ("positioning_height", "handoff_height", "pull_height")


@dataclass(frozen=True)
class TaskNumbers:
    """What a task adds to its scenario's bench: where C-IAC's targets are and how many throws."""

    entry_points: Sequence[Sequence[float]]  # task frame, m
    positioning_height: float  # m above the pad
    handoff_height: float  # m above the pad
    throws: int


@dataclass(frozen=True)
class TaskBench:
    """What a task asks of the controller the rig builds: its numbers (which C-IAC needs),
    C-IAC or not, a recogniser's model file, and C-IAC's surgeme source when it is not the
    recogniser (the experimenter's console, the operator's ground truth). The default:
    traditional teleoperation."""

    numbers: TaskNumbers | None = None
    ciac: bool = False
    model: Path | None = None
    surgemes: SurgemeSource | None = None


def in_camera(scenario: ScenarioBase, T_world_x: np.ndarray) -> list[list[float]]:
    """A world pose in the endoscope's frame, as a bench field (its last row exactly 0 0 0 1)."""
    T = np.linalg.inv(scenario.scene.T_world_camera) @ T_world_x
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return T.tolist()


def _model_rate_hz(model: Path) -> float:
    from controller.recognition.model import read_header  # torch: only with a recogniser

    return float(read_header(model)[0]["rate_hz"])


def scenario_bench(
    scenario: ScenarioBase, devices: BenchConfig, task: TaskNumbers | None = None, ciac: bool = False,
    model: Path | None = None, model_rate_hz: float | None = None, camera_source: str = LOCKSTEP_SOURCE,
    camera_api: str = "any", camera: CameraModel | None = None, with_camera: bool = True,
) -> BenchConfig:
    """`devices` (its masters, PSMs and teleoperation) with the sections `scenario` and the task describe.

    The camera section comes with the scenario's endoscope unless `with_camera` is False
    (the lock-step rig's traditional teleoperation; the wall-clock emulate keeps it for both
    controllers, whose dry runs count the frames) (`camera`: its calibration, by default
    `endoscope_model`'s); `task` with its numbers; `ciac`
    (which needs `task`) when asked; `recognition` with a model file (its rate read from the
    file unless given). BadInput naming the scenario and the field for numbers that a bench
    refuses (ranges of `controller.bench_sections`)."""
    sections: dict[str, Any] = {}
    if scenario.endoscope.enabled and with_camera:
        camera = camera if camera is not None else endoscope_model(scenario.endoscope)
        K = camera.K
        sections["camera"] = {
            "source": camera_source, "api": camera_api, "rate_hz": scenario.endoscope.camera.rate_hz,
            "width": camera.width, "height": camera.height,
            "intrinsics": {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2])},
            "distortion": camera.dist.tolist(), "T_camera_psm1": in_camera(scenario, scenario.scene.T_world_psm(1)),
        }
    if task is not None:
        sections["task"] = {
            "T_camera_task": in_camera(scenario, scenario.scene.T_world_task),
            "entry_points": [[float(v) for v in point] for point in task.entry_points],
            "positioning_height": float(task.positioning_height), "handoff_height": float(task.handoff_height),
            "pull_height": scenario.ciac.pull_height, "throws": task.throws,
        }
    if ciac:
        settings = scenario.ciac.model_dump(exclude=set(TASK_HEIGHTS))
        if settings["confidence"] == "beta":  # the ramp does not watch the camera
            settings["frame_timeout"] = FRAME_TIMEOUT
        sections["ciac"] = settings
    if model is not None:
        from controller.recognition.filters import PostConfig

        post = PostConfig()
        sections["recognition"] = {
            "model": str(model), "ema_window": post.ema_window, "threshold": post.threshold,
            "rate_hz": model_rate_hz if model_rate_hz is not None else _model_rate_hz(model)}
    data = {**devices.model_dump(mode="json", exclude_none=True, exclude=set(SYSTEM_SECTIONS)), **sections}
    try:
        return BenchConfig.model_validate(data)
    except ValidationError as error:
        raise BadInput(f"scenario {scenario.name}: its bench: {describe_validation_error(error, data)}") from None
