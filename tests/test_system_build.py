"""`build_system`: the controller a whole bench describes, and its C-IAC equal, field by field,
to the one the lock-step harness wires today (harness.lockstep.ciac_wiring.psm1_ciac)."""
from __future__ import annotations

import itertools
import threading
import time
from contextlib import ExitStack
from types import SimpleNamespace

import numpy as np
import pytest

from controller.bench import BenchConfig, BenchError
from controller.device_registry import DeviceOpenError
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.surgeme import Surgeme
from controller.system import build_system
from controller.workers import WALL_CLOCK
from firmware_io.clock import SimulatedClock
from firmware_io.endoscope import Frame, NewestFrame
from harness.lockstep.ciac_wiring import psm1_ciac
from harness.emulators.latency import LinkImpairment
from harness.emulators.sigma7 import EmulatedSigma7Server
from harness.reaching.runner import _entry_points_task
from harness.scenarios import Scenario, load_scenario
from tests.test_bench_sections import MODEL, system_bench

_channels = itertools.count()


class Frames(NewestFrame):
    """A FrameSource the test offers frames to."""

    def read(self) -> Frame | None:
        return self.take()


def _devices(stack: ExitStack, data: dict) -> dict:
    """`data` with its masters on sigma.7 servers on loopback and its PSMs on virtual buses."""
    data = {**data, "masters": {}, "psms": {}}
    run = next(_channels)
    for side, psm in (("right", "psm1"), ("left", "psm2")):
        server = EmulatedSigma7Server(impairment=LinkImpairment(delay=0.0), seed=1)
        host, port = server.start()
        stack.callback(server.close)
        data["masters"][side] = {"backend": "sigma7-tcp", "host": host, "port": port}
        data["psms"][psm] = {"backend": "psm-can", "bus": {"interface": "virtual", "channel": f"system{run}-{psm}",
                                                           "fd": True},
                             "R_camera_psm": np.array(system_bench()["camera"]["T_camera_psm1"])[:3, :3].tolist()}
    return data


def bench_of(scenario: Scenario, stack: ExitStack) -> dict:
    """The bench the lock-step rig will describe for a target-reaching scenario: its devices,
    and the sections from the scenario's numbers (PSM1's pose in the camera section, or on
    psms.psm1 when the scenario runs without the endoscope)."""
    scene, settings = scenario.scene, scenario.ciac
    T_camera_world = np.linalg.inv(scene.T_world_camera)
    data = system_bench()
    data.pop("recognition")
    data["camera"].update(T_camera_psm1=(T_camera_world @ scene.T_world_psm(1)).tolist(),
                          rate_hz=scenario.endoscope.camera.rate_hz)
    data["task"] = {"T_camera_task": (T_camera_world @ scene.T_world_task).tolist(),
                    "entry_points": [p.tolist() for p in _entry_points_task(scenario)],
                    "positioning_height": settings.positioning_height, "handoff_height": settings.handoff_height,
                    "pull_height": settings.pull_height, "throws": len(scenario.task.distances)}
    data["ciac"] = {key: getattr(settings, key) for key in (
        "confidence", "ramp_duration", "lam_max", "beta_window", "beta_w1", "beta_w0", "L1", "L2", "lead",
        "turn_rate", "intent_backend", "workspace_lo", "workspace_hi")}
    data = _devices(stack, data)
    if not scenario.endoscope.enabled:
        data.pop("camera")
        data["psms"]["psm1"].pop("R_camera_psm")
        data["psms"]["psm1"]["T_camera_psm"] = (T_camera_world @ scene.T_world_psm(1)).tolist()
    return data


def _confidence_numbers(confidence) -> dict:
    if isinstance(confidence, BetaConfidence):
        return {"kind": "beta", **{k: getattr(confidence, k) for k in ("window", "w1", "w0", "alpha0", "beta0",
                                                                        "rescale")},
                "lam_max": confidence._lam_max}
    assert isinstance(confidence, LinearRampConfidence)
    return {"kind": "ramp", "duration": confidence.duration, "start": confidence.start, "lam_max": confidence._lam_max}


@pytest.mark.parametrize("name", ["target-reaching", "target-reaching-camera"])
def test_ciac_from_the_bench_equals_the_harness_wiring_field_by_field(name):
    scenario = load_scenario(name)  # the study's ramp without the endoscope; the Beta confidence with it
    assert scenario.period == 0.001
    surgemes = SimpleNamespace(current=lambda now: Surgeme.POSITIONING)
    with ExitStack() as stack:
        bench = BenchConfig.model_validate(bench_of(scenario, stack))
        frames = Frames() if bench.camera is not None else None
        controller = build_system(bench, SimulatedClock(), stack, frame_source=frames, surgemes=surgemes)
        ours = controller.assistance[1]
        theirs = psm1_ciac(scenario, SimpleNamespace(controller=controller), surgemes,
                           _entry_points_task(scenario), scenario.ciac.positioning_height,
                           scenario.ciac.handoff_height)
    assert isinstance(ours, CiacAssistance) and ours.surgemes is surgemes
    assert ours.mapping is theirs.mapping is controller.links[1].mapping
    assert ours.blender.config.model_dump() == theirs.blender.config.model_dump()
    assert _confidence_numbers(ours.blender.confidence) == _confidence_numbers(theirs.blender.confidence)
    assert _confidence_numbers(ours.blender.confidence)["kind"] == scenario.ciac.confidence
    # the same pose through the camera frame: equal to rounding only (1e-16 here), which is
    # enough to change a lock-step command digest: see the note of issue 12's report
    np.testing.assert_allclose(ours.T_psm_task, theirs.T_psm_task, rtol=0.0, atol=1e-15)


def test_the_system_bench_builds_camera_recogniser_and_ciac_and_joins_its_threads():
    with ExitStack() as stack:
        bench = BenchConfig.model_validate(_devices(stack, system_bench()))
        frames = Frames()
        before = set(threading.enumerate())
        resources = ExitStack()
        controller = build_system(bench, SimulatedClock(), resources, frame_source=frames)
        assert controller.camera.source is frames
        np.testing.assert_array_equal(controller.camera.tracker.camera.K, bench.camera.camera_model().K)
        post = controller.recogniser.post
        assert (post.alpha, post.threshold) == (2.0 / (10 + 1), 0.8)  # the EMA 10 + threshold 0.8 of the section
        assert controller.assistance[1].surgemes is controller.recogniser
        assert isinstance(controller.assistance[1].blender.confidence, BetaConfidence)
        assert controller.vision_processing == controller.recognition_processing == WALL_CLOCK
        frames.offer(Frame(np.zeros((480, 640, 3), np.uint8), timestamp=0.001, sequence=0))
        controller.update(0.001, 0.001)
        for _ in range(200):  # wall clock: the result comes when the thread has it
            controller.update(0.002, 0.001)
            if controller.vision.counters.processed:
                break
            time.sleep(0.01)
        counters = controller.vision.counters
        assert (counters.received, counters.processed, counters.dropped) == (1, 1, 0)
        assert controller.camera.latest.board_seen is False and controller.camera.latest.sequence == 0
        workers = [t for t in set(threading.enumerate()) - before if t.name.startswith("vision")]
        assert len(workers) == 1 and workers[0].is_alive()
        resources.close()
        assert not workers[0].is_alive()


def test_what_cannot_be_built_is_a_bench_error(tmp_path):
    with ExitStack() as stack:
        data = _devices(stack, system_bench())
        data.pop("recognition")
        bench = BenchConfig.model_validate(data)
        with pytest.raises(BenchError, match=r"^ciac: C-IAC needs a surgeme source"):
            build_system(bench, SimulatedClock(), stack, frame_source=Frames())
        data = _devices(stack, system_bench())
        data["recognition"]["rate_hz"] = 10.0
        with pytest.raises(BenchError, match=rf"^recognition.rate_hz: 10 Hz, but {MODEL} samples at 20 Hz$"):
            build_system(BenchConfig.model_validate(data), SimulatedClock(), stack, frame_source=Frames())
        bad = tmp_path / "bad.srm"
        bad.write_bytes(b"not a model")
        data["recognition"].update(rate_hz=20.0, model=str(bad))
        with pytest.raises(BenchError, match=rf"^recognition.model: {bad}: not a C-IAC surgeme model file"):
            build_system(BenchConfig.model_validate(data), SimulatedClock(), stack, frame_source=Frames())
        data = _devices(stack, system_bench())
        data.pop("camera")
        data["ciac"] = {"confidence": "ramp"}
        data["psms"]["psm1"]["T_camera_psm"] = system_bench()["camera"]["T_camera_psm1"]
        data["psms"]["psm1"].pop("R_camera_psm")
        with pytest.raises(BenchError, match=r"^camera: a frame source was given, but the bench has no camera"):
            build_system(BenchConfig.model_validate(data), SimulatedClock(), stack, frame_source=Frames())
        data = _devices(stack, system_bench())
        data["camera"]["source"] = str(tmp_path / "no-such-video.mp4")
        with pytest.raises(DeviceOpenError, match=r"^camera: cv2.VideoCapture could not open .*no-such-video.mp4"):
            build_system(BenchConfig.model_validate(data), SimulatedClock(), stack)
