"""The bench file of a wall-clock suture: devices, and the camera, task, C-IAC and recognition.

`suture_bench_text` is the one place that writes the four sections of issue 12
(docs of the shape: the `camera`, `task`, `ciac` and `recognition` blocks of
/work/briefs/shared-bench.md). Until `controller/bench.py` has models for them they are
plain mappings dumped after what `dump_bench` writes; the values are those the lock-step
suture gives its controller: the endoscope's intrinsics and `T_camera_psm1` from the
scene, the four throws' entry points, C-IAC's Positioning height from the needle
(`harness.suture.assist.suture_ciac`), the scenario's `ciac` settings.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from controller.bench import BenchConfig, dump_bench
from controller.ciac import CiacConfig
from controller.recognition.filters import PostConfig
from firmware_io.endoscope import CameraModel
from harness.scenarios import Scenario
from harness.suture.world import PRESS, SutureWorld

#: the CiacSettings fields that the `task` section carries instead (the heights of the throws)
TASK_HEIGHTS = ("positioning_height", "handoff_height", "pull_height")


def _numbers(array: np.ndarray) -> list:
    """Nested lists of plain floats, rounded to 1e-12 (what a computed 1.0 or 0.0 should read)."""
    return (np.round(np.asarray(array, dtype=float), 12) + 0.0).tolist()


def suture_bench_text(bench: BenchConfig, scenario: Scenario, world: SutureWorld, camera: CameraModel,
                      camera_url: str, model: Path, model_rate_hz: float, ciac: bool, header: str) -> str:
    """The YAML of `bench` plus the camera, task, (with `ciac`) ciac and recognition sections."""
    scene = scenario.scene
    T_camera_world = np.linalg.inv(scene.T_world_camera)
    K = camera.K
    sections: dict[str, Any] = {
        "camera": {
            "source": camera_url,
            "api": "ffmpeg",
            "rate_hz": float(scenario.endoscope.camera.rate_hz),
            "width": int(camera.width),
            "height": int(camera.height),
            "intrinsics": {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2])},
            "distortion": _numbers(camera.dist),
            "T_camera_psm1": _numbers(T_camera_world @ scene.T_world_psm(1)),
        },
        "task": {
            "T_camera_task": _numbers(T_camera_world @ scene.T_world_task),
            "entry_points": [_numbers(throw.entry) for throw in world.throws],
            "positioning_height": float(world.throws[0].grasp[2]) - PRESS,
            "handoff_height": float(world.task.handoff_height),
            "pull_height": float(scenario.ciac.pull_height),
            "throws": len(world.throws),
        },
    }
    if ciac:
        settings = scenario.ciac.model_dump(mode="json", exclude=set(TASK_HEIGHTS))
        settings["reindex_on_handback"] = CiacConfig.model_fields["reindex_on_handback"].default
        if settings["confidence"] == "beta":  # a frame timeout only means something with the camera's confidence
            settings["frame_timeout"] = CiacConfig.model_fields["frame_timeout"].default
        sections["ciac"] = settings
    post = PostConfig()
    sections["recognition"] = {"model": str(model), "ema_window": post.ema_window, "threshold": post.threshold,
                               "rate_hz": float(model_rate_hz)}
    return dump_bench(bench, header) + yaml.safe_dump(sections, sort_keys=False, default_flow_style=None)
