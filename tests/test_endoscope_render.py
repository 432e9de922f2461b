"""The emulated endoscope: determinism, schedule, FrameSource semantics, ground truth."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from firmware_io.endoscope import CameraModel, Frame, FrameSource
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ScenePoses
from harness.emulators.endoscope_faults import CoverTarget
from harness.scene import Scene

SCENE = Scene()


def _poses(seed: int) -> ScenePoses:
    q1 = view_joints(np.random.default_rng(seed), SCENE)
    return ScenePoses.from_joints(SCENE, q1, park_joints(SCENE))


def _camera() -> EmulatedEndoscope:
    return EmulatedEndoscope(CameraModel(), SCENE.T_world_camera, EndoscopeConfig(seed=7))


def test_same_seed_gives_byte_identical_frames_and_another_seed_does_not() -> None:
    poses = [_poses(s) for s in range(3)]
    a, b = _camera(), _camera()
    c = EmulatedEndoscope(CameraModel(), SCENE.T_world_camera, EndoscopeConfig(seed=8))
    for k, p in enumerate(poses):
        fa, fb, fc = (cam.capture(k / 30, p).frame for cam in (a, b, c))
        assert fa.image.tobytes() == fb.image.tobytes()
        assert (fa.timestamp, fa.sequence) == (fb.timestamp, fb.sequence) == (k / 30, k)
        assert fa.image.tobytes() != fc.image.tobytes()
        # the seed changes only the sensor noise: 2 grey levels rms
        noise = fa.image.astype(float) - fc.image.astype(float)
        assert 1.5 < noise.std() < 4.0


def test_frames_are_due_at_the_rate_and_read_returns_each_once() -> None:
    cam, poses = _camera(), _poses(0)
    assert isinstance(cam, FrameSource)
    assert cam.read() is None
    captured = []
    for tick in range(0, 200):  # 200 ms at 1 kHz
        now = tick / 1000
        if cam.due(now):
            captured.append(cam.capture(now, poses).frame.timestamp)
    assert captured == pytest.approx([0.0, 0.034, 0.067, 0.1, 0.134, 0.167], abs=1e-9)
    newest = cam.read()
    assert newest is not None and newest.sequence == 5 and cam.read() is None


def test_truth_reports_what_was_covered() -> None:
    cam, poses = _camera(), _poses(0)
    clear = cam.capture(0.0, poses).truth
    assert clear.board_hidden == 0.0 and clear.keydot_hidden == 0.0 and clear.keydot_tilt_deg < 50
    for fraction in (0.25, 0.5, 1.0):
        truth = cam.capture(0.0, poses, [CoverTarget(target="board", fraction=fraction),
                                         CoverTarget(target="keydot", fraction=fraction)]).truth
        assert truth.board_hidden == pytest.approx(fraction, abs=0.08)
        assert truth.keydot_hidden == pytest.approx(fraction, abs=0.08)


def test_keydot_facing_away_counts_as_hidden() -> None:
    q1 = view_joints(np.random.default_rng(0), SCENE)
    q1[3] += np.pi  # roll the tool half a turn: the plate faces away
    truth = _camera().capture(0.0, ScenePoses.from_joints(SCENE, q1, park_joints(SCENE))).truth
    assert truth.keydot_tilt_deg > 90 and truth.keydot_hidden == 1.0


def test_board_is_drawn_where_the_camera_model_projects_it() -> None:
    cam = EmulatedEndoscope(CameraModel(), SCENE.T_world_camera, EndoscopeConfig(noise_sigma=0, blur_sigma=0))
    gray = cv2.cvtColor(cam.capture(0.0, _poses(0)).frame.image, cv2.COLOR_BGR2GRAY)
    from controller import markers

    board = markers.make_board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    obj = board.getChessboardCorners()[ids.ravel()]
    T = np.linalg.inv(SCENE.T_world_camera) @ SCENE.T_world_task @ markers.T_TASK_BOARD
    expected = cam.camera.project((T[:3, :3] @ obj.T).T + T[:3, 3])
    assert len(ids) == 24
    assert np.abs(corners.reshape(-1, 2) - expected).max() < 0.25  # px


def test_camera_model_matches_opencv_and_rejects_bad_input() -> None:
    cam = CameraModel(dist=np.array([-0.08, 0.02, 0.001, -0.002, 0.003]))
    P = np.random.default_rng(0).uniform([-0.05, -0.04, 0.1], [0.05, 0.04, 0.2], (20, 3))
    ref = cv2.projectPoints(P, np.zeros(3), np.zeros(3), cam.K, cam.dist)[0].reshape(-1, 2)
    assert np.abs(cam.project(P) - ref).max() < 1e-9
    half = cam.scaled(320, 240)
    assert half.K[0, 0] == 400 and half.K[1, 2] == 120
    with pytest.raises(ValueError, match="dist"):
        CameraModel(dist=np.zeros(4))
    with pytest.raises(ValueError, match="K must be"):
        CameraModel(K=np.eye(3) * 2)
    with pytest.raises(ValueError, match="uint8 BGR"):
        Frame(image=np.zeros((4, 4), np.uint8), timestamp=0.0, sequence=0)
    with pytest.raises(ValueError, match="finite"):
        Frame(image=np.zeros((4, 4, 3), np.uint8), timestamp=float("nan"), sequence=0)
