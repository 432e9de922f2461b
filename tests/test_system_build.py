"""`build_system`: the controller a whole bench describes; and the lock-step rig's C-IAC, built
by it from the bench the rig describes, holds the numbers the scenario and the task hold."""
from __future__ import annotations

import itertools
import threading
import time
from contextlib import ExitStack

import numpy as np
import pytest

from controller.bench import BenchConfig, BenchError
from controller.device_registry import DeviceOpenError
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.system import build_system
from controller.workers import LOCKSTEP, WALL_CLOCK
from firmware_io.clock import SimulatedClock
from firmware_io.endoscope import Frame, NewestFrame
from harness.emulators.latency import LinkImpairment
from harness.exit_status import BadInput
from harness.emulators.sigma7 import EmulatedSigma7Server
from harness.lockstep.rig import build_rig
from harness.reaching.runner import ReachingRun
from harness.scenarios import load_scenario
from harness.suture.runner import SutureRun
from harness.suture.world import PRESS
from test_bench_sections import MODEL, system_bench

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


def _reaching_entry_points(scenario) -> list[tuple]:
    """The study's entry points (task frame): on the line from the start, on the tissue surface."""
    task = scenario.task
    direction = np.asarray(task.direction) / np.linalg.norm(task.direction)
    return [(*(np.asarray(task.start[:2]) + d * direction[:2]), task.surface_z) for d in task.distances]


def _rig_ciac(scenario, task):
    """The rig's C-IAC on PSM1 for `task` (a ReachingRun or SutureRun), and the rig, closed."""
    rig = build_rig(scenario, 1, task.start_joints(), task=task.bench())
    try:
        assert rig.controller.vision_processing == rig.controller.recognition_processing == LOCKSTEP
        return rig.controller.assistance.get(1), rig
    finally:
        rig.close()


def _expected_confidence(settings, confidence) -> None:
    """`confidence` is the scenario's: the ramp or the Beta model, with its numbers."""
    if settings.confidence == "beta":
        assert isinstance(confidence, BetaConfidence)
        assert (confidence.window, confidence.w1, confidence.w0, confidence.alpha0, confidence.beta0) == (
            settings.beta_window, settings.beta_w1, settings.beta_w0, 1.0, 1.0)
    else:
        assert isinstance(confidence, LinearRampConfidence)
        assert confidence.duration == settings.ramp_duration
    assert confidence._lam_max == settings.lam_max


def _expected_config(config, scenario) -> None:
    """The CiacConfig fields that come from the scenario's `ciac` settings (and its endoscope)."""
    settings = scenario.ciac
    for key in ("workspace_lo", "workspace_hi", "pull_height", "L1", "L2", "lead", "turn_rate", "intent_backend"):
        assert getattr(config, key) == getattr(settings, key), key
    assert config.dt == scenario.period == 0.001
    assert config.reindex_on_handback is True
    if settings.confidence == "beta":
        assert config.frame_timeout == 0.1
        assert config.frame_period == pytest.approx(1.0 / scenario.endoscope.camera.rate_hz, rel=1e-15)
    else:
        assert config.frame_timeout is None


def _expected_pose(assist: CiacAssistance, scenario) -> None:
    # the task frame in PSM1's base, through the camera frame: equal to rounding only (1e-17
    # here), which is enough to change a lock-step command digest (see issue 12's report)
    scene = scenario.scene
    np.testing.assert_allclose(assist.T_psm_task, np.linalg.inv(scene.T_world_psm(1)) @ scene.T_world_task,
                               rtol=0.0, atol=1e-15)


@pytest.mark.parametrize("name", ["target-reaching", "target-reaching-camera"])
def test_the_rigs_ciac_in_target_reaching_holds_the_scenarios_numbers(name):
    scenario = load_scenario(name)  # the study's ramp without the endoscope; the Beta confidence with it
    task = ReachingRun(scenario, 1, "ciac")
    assist, rig = _rig_ciac(scenario, task)
    assert isinstance(assist, CiacAssistance) and assist.surgemes is task.experimenter
    assert assist.mapping is rig.controller.links[1].mapping
    config = assist.blender.config
    np.testing.assert_allclose(config.entry_points, _reaching_entry_points(scenario), rtol=0.0, atol=1e-15)
    assert len(config.entry_points) == 4
    assert (config.positioning_height, config.handoff_height) == (scenario.ciac.positioning_height,
                                                                  scenario.ciac.handoff_height)
    _expected_config(config, scenario)
    _expected_confidence(scenario.ciac, assist.blender.confidence)
    _expected_pose(assist, scenario)
    assert (rig.bench.camera is not None) == scenario.endoscope.enabled
    if rig.bench.camera is not None:
        assert rig.controller.camera.source is rig.frames  # the lock-step camera's delayed frames


@pytest.mark.parametrize("model", [None, MODEL])
def test_the_rigs_ciac_in_the_suture_holds_the_throws_and_the_needles_heights(model):
    scenario = load_scenario("four-throw-suture")
    task = SutureRun(scenario, 1, "ciac", model=model)
    assist, rig = _rig_ciac(scenario, task)
    world = task.world
    config = assist.blender.config
    assert config.entry_points == tuple(tuple(t.entry) for t in world.throws) == (
        (0.045, -0.01, 0.0), (0.03, -0.01, 0.0), (0.015, -0.01, 0.0), (0.0, -0.01, 0.0))
    assert config.positioning_height == world.throws[0].grasp[2] - PRESS != scenario.ciac.positioning_height
    assert config.handoff_height == scenario.task.handoff_height
    _expected_config(config, scenario)
    _expected_confidence(scenario.ciac, assist.blender.confidence)
    _expected_pose(assist, scenario)
    if model is None:  # the operator's ground truth, no recogniser
        assert assist.surgemes is task._truth and rig.controller.recogniser is None
    else:  # the recogniser, with the paper's EMA 10 and threshold 0.8
        assert assist.surgemes is rig.controller.recogniser
        assert (rig.controller.recogniser.post.alpha, rig.controller.recogniser.post.threshold) == (2.0 / 11, 0.8)


def test_a_traditional_rig_has_no_ciac_nor_camera_and_a_scenario_the_bench_refuses_is_bad_input():
    """Traditional teleoperation reads no marker: its controller gets no camera section, no
    feed and no tracker, with the scenario's endoscope enabled all the same."""
    scenario = load_scenario("four-throw-suture")
    assert scenario.endoscope.enabled
    assist, rig = _rig_ciac(scenario, SutureRun(scenario, 1, "traditional"))
    assert assist is None and rig.controller.assistance == {} and rig.bench.ciac is rig.bench.task is None
    assert rig.bench.camera is None and rig.frames is None
    assert rig.controller.camera is None and rig.controller.vision is None and rig.controller.recogniser is None
    fast = scenario.model_copy(update={"ciac": scenario.ciac.model_copy(update={"turn_rate": 20.0})})
    with pytest.raises(BadInput, match=r"^scenario four-throw-suture: its bench: ciac.turn_rate: Input should be "
                                       r"less than or equal to 10, got 20.0$"):
        build_rig(fast, 1, SutureRun(fast, 1, "ciac").start_joints(), task=SutureRun(fast, 1, "ciac").bench())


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


def test_emulates_ports_file_carries_the_sections_the_rig_builds_its_controller_from(tmp_path):
    from controller.bench import load_bench
    from harness.emulate_bench import suture_bench_text
    from harness.lockstep.camera_link import endoscope_model

    scenario = load_scenario("four-throw-suture")
    task = SutureRun(scenario, 1, "ciac", model=MODEL)
    rig = build_rig(scenario, 1, task.start_joints(), task=task.bench())
    rig.close()
    url = "http://127.0.0.1:8090/endoscope.mjpg"
    ports_file = tmp_path / "B.yaml"
    ports_file.write_text(suture_bench_text(rig.bench, scenario, task.world, endoscope_model(scenario.endoscope), url,
                                            MODEL, 20.0, True, "a test"))
    written = load_bench(ports_file)
    assert written.camera == rig.bench.camera.model_copy(update={"source": url, "api": "ffmpeg"})
    assert rig.bench.camera.source == "lockstep"
    assert (written.task, written.ciac, written.recognition) == (rig.bench.task, rig.bench.ciac, rig.bench.recognition)
    assert (written.masters, written.psms, written.teleop) == (rig.bench.masters, rig.bench.psms, rig.bench.teleop)
    assert written.ciac.frame_timeout == 0.1 and written.ciac.confidence == "beta" and written.task.throws == 4
