"""The bench file of a wall-clock suture: devices, and the camera, task, C-IAC and recognition.

`suture_bench_text` writes what the emulated devices are (`bench`, from
`harness.emulate_suture.WallClockSuture.start`) with the four sections of issue 12 from
`harness.lockstep.scenario_bench.scenario_bench`, the function the lock-step rig builds its
controller's bench with: the endoscope's calibration and `T_camera_psm1` from the scene,
the throws' entry points and the needle's Positioning height
(`harness.suture.assist.suture_numbers`), the scenario's `ciac` settings, the model file.
Only the camera's source differs: the MJPEG stream that emulate serves.
"""
from __future__ import annotations

from pathlib import Path

from controller.bench import BenchConfig, dump_bench
from firmware_io.endoscope import CameraModel
from harness.lockstep.scenario_bench import scenario_bench
from harness.scenarios import Scenario
from harness.suture.assist import suture_numbers
from harness.suture.world import SutureWorld


def suture_bench_text(bench: BenchConfig, scenario: Scenario, world: SutureWorld, camera: CameraModel,
                      camera_url: str, model: Path, model_rate_hz: float, ciac: bool, header: str) -> str:
    """The YAML of `bench` plus the camera, task, (with `ciac`) ciac and recognition sections,
    validated as `controller.bench.load_bench` reads them; `camera` is the calibration the
    stream renders with."""
    system = scenario_bench(scenario, bench, suture_numbers(world, len(world.throws)), ciac, model, model_rate_hz,
                            camera_source=camera_url, camera_api="ffmpeg", camera=camera)
    return dump_bench(system, header)
