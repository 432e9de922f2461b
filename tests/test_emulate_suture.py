"""`ciac-harness emulate --scenario four-throw-suture`: the suture world served at wall clock.

In-process: the command runs in the test's main thread (it installs its SIGTERM handler
there) on free ports, while a second thread plays the other side as the controller
process would: it waits for the ports file, reads an endoscope frame from the MJPEG URL
with `cv2.VideoCapture`, builds the production controller from the file's device
sections and runs it until the operator starts, then interrupts the command as Ctrl-C
does. Behaviour only: what was served and written, never how fast.
"""
from __future__ import annotations

import _thread
import json
import threading
import time
from contextlib import ExitStack
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from controller.assembly import build_controller
from controller.bench import BenchConfig
from controller.surgeme import Surgeme
from firmware_io.clock import MonotonicClock, SimulatedClock
from harness import cli
from harness.emulate import PERIOD, Pacer
from harness.emulate_suture import WallClockSuture
from harness.scenarios import load_scenario
from harness.suture.world import PRESS, SutureWorld

DEVICE_SECTIONS = ("name", "description", "masters", "psms", "teleop")
NEW_SECTIONS = ("camera", "task", "ciac", "recognition")
BUNDLED_MODEL = Path(cli.__file__).parent / "models" / "suture-expert.srm"


def _wait_for(predicate, what: str, timeout: float = 90.0) -> None:
    """A safety net for a stuck start, not a timing check."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.05)


def _timeline(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


class _ControllerSide:
    """What the other process does, in a thread: read the bench, a frame, drive the arms."""

    def __init__(self, ports_file: Path, timeline_file: Path) -> None:
        self.ports_file, self.timeline_file = ports_file, timeline_file
        self.bench: dict = {}
        self.frame: np.ndarray | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            _wait_for(self.ports_file.exists, "the ports file")
            self.bench = yaml.safe_load(self.ports_file.read_text())
            capture = cv2.VideoCapture(self.bench["camera"]["source"], cv2.CAP_FFMPEG)
            try:
                ok, self.frame = capture.read()
            finally:
                capture.release()
            devices = BenchConfig.model_validate({k: self.bench[k] for k in DEVICE_SECTIONS if k in self.bench})
            with ExitStack() as resources:
                clock = MonotonicClock()
                controller = build_controller(devices, clock, resources)
                stop = threading.Event()
                pacer = threading.Thread(target=Pacer(clock).run,
                                         args=(lambda now: controller.update(now, PERIOD),), kwargs={"stop": stop})
                pacer.start()
                try:
                    _wait_for(lambda: _timeline(self.timeline_file).get("started_monotonic") is not None,
                              "the operator to start")
                finally:
                    stop.set()
                    pacer.join()
        except BaseException as error:  # reported by the test, after the command has stopped
            self.error = error
        finally:
            _thread.interrupt_main()  # Ctrl-C for the command in the main thread


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    folder = tmp_path_factory.mktemp("emulate-suture")
    ports_file = folder / "B.yaml"
    side = _ControllerSide(ports_file, folder / "B.timeline.json")
    side.thread.start()
    try:
        status = cli.main(["emulate", "--scenario", "four-throw-suture", "--skill", "novice", "--free-ports",
                           "--ports-file", str(ports_file), "--duration", "300"])
    except KeyboardInterrupt:  # the interrupt landed outside the command's own handler
        status = 0
    side.thread.join(timeout=30)
    if side.error is not None:
        raise side.error
    return status, side, folder


def test_the_endoscope_is_served_as_mjpeg_on_loopback_and_decodes_to_a_640x480_frame(served):
    status, side, _ = served
    assert status == 0
    assert side.bench["camera"]["source"].startswith("http://127.0.0.1:")
    assert side.frame is not None and side.frame.shape == (480, 640, 3)
    assert side.frame.std() > 5.0  # a rendered scene, not a blank image


def test_the_ports_file_has_the_four_sections_with_the_scenes_values(served):
    _, side, _ = served
    bench = side.bench
    assert set(NEW_SECTIONS) <= set(bench)
    scenario = load_scenario("four-throw-suture")
    scene = scenario.scene
    world = SutureWorld(scenario.task, scene)
    camera = bench["camera"]
    T_camera_psm1 = np.linalg.inv(scene.T_world_camera) @ scene.T_world_psm(1)
    np.testing.assert_allclose(camera["T_camera_psm1"], T_camera_psm1, atol=1e-11)
    assert camera["intrinsics"] == {"fx": 800.0, "fy": 800.0, "cx": 320.0, "cy": 240.0}
    assert camera["distortion"] == [-0.08, 0.02, 0.0, 0.0, 0.0]
    assert (camera["width"], camera["height"], camera["rate_hz"]) == (640, 480, 30.0)
    task = bench["task"]
    np.testing.assert_allclose(task["T_camera_task"], np.linalg.inv(scene.T_world_camera) @ scene.T_world_task,
                               atol=1e-11)
    assert task["entry_points"] == [[0.045, -0.01, 0.0], [0.03, -0.01, 0.0], [0.015, -0.01, 0.0], [0.0, -0.01, 0.0]]
    assert task["positioning_height"] == pytest.approx(world.throws[0].grasp[2] - PRESS, abs=1e-12)
    assert task["positioning_height"] == pytest.approx(0.0168778, abs=1e-6)  # the needle's, not ciac's 0.004
    assert (task["handoff_height"], task["pull_height"], task["throws"]) == (0.02, 0.01, 4)
    ciac = bench["ciac"]
    assert (ciac["confidence"], ciac["beta_window"], ciac["turn_rate"], ciac["frame_timeout"]) == ("beta", 30, 1.5, 0.1)
    assert ciac["reindex_on_handback"] is True and "positioning_height" not in ciac
    recognition = bench["recognition"]
    assert Path(recognition["model"]) == BUNDLED_MODEL.resolve()
    assert (recognition["ema_window"], recognition["threshold"], recognition["rate_hz"]) == (10, 0.8, 20.0)
    np.testing.assert_allclose(bench["psms"]["psm1"]["R_camera_psm"], T_camera_psm1[:3, :3], atol=1e-11)
    assert bench["teleop"] == {"scale": 0.3, "heartbeat_timeout": 0.1}


def test_the_timeline_starts_with_positioning_once_a_controller_enables_both_arms(served):
    _, _, folder = served
    timeline = json.loads((folder / "B.timeline.json").read_text())
    assert isinstance(timeline["started_monotonic"], float) and timeline["skill"] == "novice"
    assert timeline["transitions"][0] == {"time": 0.0, "surgeme": "Positioning", "surgeme_id": 0, "throw": 1}
    assert timeline["finished"] is False and timeline["end"] is None


def test_the_operator_sutures_from_what_it_sees_through_a_controller_on_the_services():
    """The services stepped on a simulated clock, with the production controller on the same
    clock and thread (its masters' and buses' links as in a dry run): once both arms are
    enabled the expert positions the needle, pushes it in at the first entry mark."""
    scenario = load_scenario("four-throw-suture")
    clock = SimulatedClock()
    suture = WallClockSuture(scenario, "expert", seed=1, clock=clock)
    try:
        bench = suture.start()
        built = threading.Event()

        def handshake() -> None:  # the socketcand server answers only when pumped
            while not built.is_set():
                suture.dvrk.socketcand.pump(clock.now())
                built.wait(0.001)

        pump = threading.Thread(target=handshake, daemon=True)
        pump.start()
        with ExitStack() as resources:
            try:
                controller = build_controller(bench, clock, resources)
            finally:
                built.set()
                pump.join()
            needle = suture.needle
            while clock.now() < 12.0 and not any(e.kind == "inserted" for e in needle.events):
                now = clock.advance(PERIOD)
                suture.step(now)
                controller.update(now, PERIOD)
            states = {arm: link.supervisor.state.name for arm, link in controller.links.items()}
    finally:
        suture.close()
    assert suture.started and states == {1: "ENABLED", 2: "ENABLED"}
    transitions = suture.operator.transitions
    assert [(throw, surgeme) for _, throw, surgeme in transitions[:2]] == [(1, Surgeme.POSITIONING), (1, Surgeme.PUSH)]
    inserted = next(e for e in suture.needle.events if e.kind == "inserted")
    entry = suture.world.throws[0].entry
    assert np.hypot(*(np.array(inserted.detail["point"][:2]) - entry[:2])) <= suture.needle.entry_radius
    camera = suture.camera.figures()
    assert camera["offered"] > 0 and camera["published"] > 0 and not camera["link_lost"]


@pytest.mark.parametrize("flags, named", [
    (["--scenario", "nope"], "no scenario 'nope'"),
    (["--scenario", "four-throw-suture", "--skill", "bad"], "argument --skill: invalid choice: 'bad'"),
    (["--scenario", "target-reaching"], "task.kind: expected four_throw_suture"),
    (["--skill", "novice"], "--skill: only with --scenario"),
    (["--scenario", "four-throw-suture", "--hand", "still"], "--hand still: with --scenario"),
])
def test_a_bad_flag_is_one_line_and_exit_status_2_with_nothing_written(tmp_path, capsys, flags, named):
    ports_file = tmp_path / "B.yaml"
    status = cli.main(["emulate", "--free-ports", "--ports-file", str(ports_file), "--duration", "1", *flags])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and named in err, err
    assert list(tmp_path.iterdir()) == []
