"""The wall-clock endoscope in its own process: renders what is offered, serves it, and a
dead camera never stops the stepping thread."""
from __future__ import annotations

import os
import urllib.request

import numpy as np
import pytest

from harness.emulate_camera import CameraProcess, Snapshot
from harness.emulators.endoscope import ScenePoses
from harness.scenarios import load_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("four-throw-suture")


def _snapshot(scenario, t: float) -> Snapshot:
    scene = scenario.scene
    tip = np.eye(4)
    tip[:3, 3] = scene.T_world_task[:3, 3] + [0.0, 0.0, 0.03]
    poses = ScenePoses(scene.T_world_task, tip, tip, scene.T_world_psm(1)[:3, 3].copy(),
                       scene.T_world_psm(2)[:3, 3].copy())
    return Snapshot(t, poses, np.zeros((0, 3)))


def test_offered_snapshots_are_rendered_in_the_camera_process_and_counted(scenario):
    camera = CameraProcess(scenario, seed=1)
    camera.start()
    try:
        assert camera.url.startswith("http://127.0.0.1:")
        for i in range(5):
            camera.offer(_snapshot(scenario, i / 30.0))
        with urllib.request.urlopen(camera.url.replace("stream.mjpg", "occlusion"), data=b"half") as answer:
            pytest.fail(f"a bad occlusion value was accepted: {answer.status}")
    except urllib.error.HTTPError as error:
        assert error.code == 400  # the switch lives in the camera's process and refuses 'half'
    finally:
        camera.close()
    figures = camera.figures()
    assert figures["offered"] == 5 and not figures["link_lost"]
    assert figures["published"] + figures["superseded"] + figures["lost"] == 5
    assert figures["published"] >= 1


def test_a_dead_camera_process_is_counted_and_never_raises_into_the_step(scenario):
    camera = CameraProcess(scenario, seed=1)
    camera.start()
    camera._process.kill()
    camera._process.join()
    for i in range(3):
        camera.offer(_snapshot(scenario, i / 30.0))  # a broken pipe: counted, not raised
    camera.close()
    figures = camera.figures()
    assert figures["link_lost"] and figures["published"] is None


def test_the_camera_leaves_a_real_time_policy_it_was_started_with(scenario):
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (AttributeError, OSError):
        pytest.skip("SCHED_FIFO is not allowed here")
    try:
        camera = CameraProcess(scenario, seed=1)
        camera.start()  # spawned while this process is real-time: it starts at SCHED_FIFO 1
    finally:
        os.sched_setscheduler(0, *before)
    try:
        assert os.sched_getscheduler(camera._process.pid) == os.SCHED_OTHER
    finally:
        camera.close()
