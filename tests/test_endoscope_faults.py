"""Feed faults and occluders: what the emulator hides, it records; the tracker agrees."""
from __future__ import annotations

import numpy as np
import pytest

from controller.vision import MarkerTracker, Refusal
from firmware_io.endoscope import CameraModel
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ScenePoses
from harness.emulators.endoscope_faults import (
    CoverTarget, CrossingInstrument, EndoscopeFaults, FaultyEndoscope, FeedFault, ImagePolygon, RandomFeedFaults,
)
from harness.scene import Scene

SCENE = Scene()
CAMERA = CameraModel()


def _endoscope(faults: EndoscopeFaults, seed: int = 3) -> FaultyEndoscope:
    return FaultyEndoscope(EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=seed)), faults)


def _moving_poses(n: int, seed: int) -> list[ScenePoses]:
    """PSM1 swaying slowly around a pose in view, 30 Hz."""
    q0 = view_joints(np.random.default_rng(seed), SCENE, max_tilt_deg=40.0)
    q2 = park_joints(SCENE)
    return [ScenePoses.from_joints(SCENE, q0 + np.array([0.02, 0.02, 0.002, 0.05, 0.05, 0.05]) * np.sin(k / 15 + np.arange(6)), q2)
            for k in range(n)]


def test_dropped_and_frozen_windows() -> None:
    cam = _endoscope(EndoscopeFaults(feed=[FeedFault(kind="drop", start=0.1, end=0.2), FeedFault(kind="freeze", start=0.3, end=0.4)]))
    tracker = MarkerTracker(CAMERA)
    poses = _moving_poses(1, 0)[0]
    kinds = []
    for k in range(15):
        now = k / 30
        rendered = cam.capture(now, poses)
        read = cam.read()
        truth = rendered.truth
        if truth.dropped:
            assert rendered.frame is None and read is None and truth.board_hidden == 1.0
            kinds.append("drop")
            continue
        assert read is rendered.frame
        result = tracker.process(read, now=now)
        if truth.frozen:
            assert read.timestamp < now - 1e-9  # stale timestamp, same image as the last good frame
            assert result.board.reason is Refusal.FROZEN and result.keydot.reason is Refusal.FROZEN
            kinds.append("freeze")
        else:
            assert result.board_seen and result.keydot_seen
            kinds.append("ok")
    assert kinds == ["ok"] * 3 + ["drop"] * 3 + ["ok"] * 3 + ["freeze"] * 3 + ["ok"] * 3
    assert [t.sequence for t in cam.log] == list(range(15))  # a dropped frame spends its number
    assert [t.frozen for t in cam.log].count(True) == 3


def test_random_feed_faults_are_seeded() -> None:
    spec = EndoscopeFaults(random=RandomFeedFaults(drop_frames=0.1, freeze_frames=0.1, burst=0.02, burst_frames=5), seed=11)
    logs = []
    for _ in range(2):
        cam = _endoscope(spec)
        poses = _moving_poses(1, 0)[0]
        for k in range(200):
            cam.capture(k / 30, poses)
        logs.append([(t.dropped, t.frozen) for t in cam.log])
    assert logs[0] == logs[1]
    dropped = sum(d for d, _ in logs[0]) / 200
    frozen = sum(f for _, f in logs[0]) / 200
    assert 0.1 < dropped < 0.4 and 0.03 < frozen < 0.2


def test_wholly_hidden_targets_are_never_detected() -> None:
    cam = _endoscope(EndoscopeFaults(occluders=[CoverTarget(target="board", fraction=1.0), CoverTarget(target="keydot", fraction=1.0)]))
    tracker = MarkerTracker(CAMERA)
    for k, poses in enumerate(_moving_poses(60, 1)):
        rendered = cam.capture(k / 30, poses)
        result = tracker.process(rendered.frame, now=k / 30)
        assert rendered.truth.board_hidden == 1.0 and rendered.truth.keydot_hidden == 1.0
        assert not result.board_seen and not result.keydot_seen


def test_unoccluded_targets_are_detected_in_99_percent_of_frames() -> None:
    seen, frames = np.zeros(2), np.zeros(2)
    for seed in range(3):
        cam, tracker = _endoscope(EndoscopeFaults(), seed), MarkerTracker(CAMERA)
        for k, poses in enumerate(_moving_poses(60, 10 + seed)):
            rendered = cam.capture(k / 30, poses)
            result = tracker.process(rendered.frame, now=k / 30)
            shown = np.array([rendered.truth.board_hidden == 0.0, rendered.truth.keydot_hidden == 0.0])
            seen += shown * [result.board_seen, result.keydot_seen]
            frames += shown
    assert np.all(frames >= 100), frames
    assert np.all(seen / frames >= 0.99), (seen, frames)


def test_partial_covers_and_crossing_instrument_are_in_the_truth() -> None:
    crossing = CrossingInstrument(origin=(-60.0, 150.0), destination=(700.0, 150.0), angle_deg=90.0, width=60.0, start=0.0, end=1.0)
    cam = _endoscope(EndoscopeFaults(occluders=[crossing]))
    poses = _moving_poses(1, 2)[0]
    hidden = [cam.capture(k / 30, poses).truth.board_hidden for k in range(30)]
    assert max(hidden) > 0.2 and hidden[0] == 0.0 and hidden[-1] == 0.0  # it passes over the board and leaves
    assert all(t.faults == ("occluder:instrument",) for t in cam.log)
    blot = ImagePolygon(points=[(0, 0), (640, 0), (640, 480), (0, 480)])
    rendered = _endoscope(EndoscopeFaults(occluders=[blot])).capture(0.0, poses)
    assert rendered.truth.board_hidden == 1.0 and rendered.truth.keydot_hidden == 1.0
    with pytest.raises(ValueError):
        CoverTarget(target="board", fraction=1.5)
