"""The parts of the wall-clock dry run that need no second process: emulate's occlusion
switch on the MJPEG server (real HTTP on loopback, the real renderer and tracker), and the
dry run's scoring of the online surgemes against emulate's timeline."""
from __future__ import annotations

import urllib.error
import urllib.request
from types import SimpleNamespace

import pytest

from controller.surgeme import Surgeme
from controller.vision import MarkerTracker
from harness.dry_run_task import TaskWatch
from harness.emulate_camera import EndoscopeStream
from harness.lockstep.camera_link import endoscope_model, scenario_endoscope
from harness.emulators.mjpeg import MjpegServer
from harness.scenarios import load_scenario
from harness.suture.runner import start_joints
from harness.suture.task import SutureTask
from harness.suture.world import SutureWorld


def _post(url: str, body: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=body.encode(), method="POST"), timeout=10) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def test_the_occlusion_switch_answers_on_loopback_and_refuses_what_it_does_not_know():
    seen: list[str] = []

    def occlusion(mode: str) -> None:
        if mode not in ("full", "off"):
            raise ValueError(f"occlusion: expected full or off, got {mode!r}")
        seen.append(mode)

    with MjpegServer(controls={"occlusion": occlusion}) as server:
        url = server.control_url("occlusion")
        assert url.startswith("http://127.0.0.1:") and url == server.url.replace("/stream.mjpg", "/occlusion")
        assert _post(url, "full")[0] == 200
        with urllib.request.urlopen(url + "?off", timeout=10) as reply:
            assert reply.status == 200
        status, text = _post(url, "half")
        assert status == 400 and "expected full or off" in text
        assert _post(server.control_url("lights"), "on")[0] == 404
    assert seen == ["full", "off"]


def _scene_poses():
    """The suture scene at its start, as emulate's stepping thread would snapshot it."""
    from harness.emulate import EmulatedDvrk, EmulatePorts

    scenario = load_scenario("four-throw-suture", SutureTask)
    world = SutureWorld(scenario.task, scenario.scene)
    dvrk = EmulatedDvrk(EmulatePorts(), scene=scenario.scene, joints=start_joints(world, scenario.scene, scenario.task))
    try:
        psms = dvrk.psms
        from harness.emulators.endoscope import ScenePoses

        poses = ScenePoses(scenario.scene.T_world_task, psms[1].tool_pose_world(), psms[2].tool_pose_world(),
                           scenario.scene.T_world_psm(1)[:3, 3].copy(), scenario.scene.T_world_psm(2)[:3, 3].copy())
    finally:
        dvrk.close()
    return scenario, poses


def test_a_full_occlusion_hides_every_marker_until_it_is_switched_off():
    scenario, poses = _scene_poses()
    model, endoscope = endoscope_model(scenario.endoscope), scenario_endoscope(scenario, seed=1)
    tracker = MarkerTracker(model)
    with MjpegServer() as server:
        stream = EndoscopeStream(endoscope, server)
        seen = []
        for mode in ("off", "full", "off"):
            stream.occlude(mode)
            frame = endoscope.capture(len(seen) / 30.0, poses, stream.scene()).frame
            result = tracker.process(frame, frame.timestamp)
            seen.append((result.board_seen, result.keydot_seen))
        with pytest.raises(ValueError, match="occlusion: expected"):
            stream.occlude("half")
    # the board is in view at the start (the keydot faces away from the camera there)
    assert seen == [(True, False), (False, False), (True, False)]


def _watch(emitted: list[tuple[float, int | None]]) -> TaskWatch:
    controller = SimpleNamespace(assistance={}, recogniser=SimpleNamespace(current=lambda now: None))
    watch = TaskWatch(controller, SimpleNamespace(task=None))
    watch.emitted = emitted
    return watch


def test_the_online_accuracy_is_scored_on_the_20_hz_grid_against_the_timeline_on_the_shared_clock():
    P, U = int(Surgeme.POSITIONING), int(Surgeme.PUSH)
    # the operator started at monotonic 100 s; the controller's time 0 was monotonic 98 s
    timeline = {"started_monotonic": 100.0, "end": 4.0,
                "transitions": [{"time": 0.0, "surgeme_id": P}, {"time": 2.0, "surgeme_id": U}]}
    # controller time: undecided until 3 s (scenario 1 s), Positioning until 5 s (3 s), then Push
    watch = _watch([(0.0, None), (3.0, P), (5.0, U)])
    accuracy, scored = watch._accuracy(end=10.0, timeline=timeline, clock_origin=98.0)
    # scenario 0..4 s: wrong 0-1 (undecided), right 1-2, wrong 2-3 (still Positioning), right 3-4
    assert scored == pytest.approx(4.0)
    assert accuracy == pytest.approx(0.5, abs=0.013)
    assert _watch([(0.0, P)])._accuracy(10.0, None, 98.0) == (None, 0.0)


@pytest.mark.parametrize("flags, named", [
    (["--timeline", "no-such-timeline.json"], "--timeline no-such-timeline.json: cannot read it as JSON"),
    (["--realtime", "1"], "--realtime: expected a SCHED_FIFO priority from 2 to 99, got 1"),
    (["--realtime", "100"], "--realtime: expected a SCHED_FIFO priority from 2 to 99, got 100"),
])
def test_a_bad_dry_run_flag_is_one_line_and_exit_status_2_with_nothing_written(tmp_path, capsys, flags, named):
    from harness.cli import main

    out = tmp_path / "OUT.json"
    assert main(["controller", "--bench", "emulated", "--json", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and not out.exists()
