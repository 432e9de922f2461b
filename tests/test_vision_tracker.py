"""MarkerTracker on rendered frames: pose accuracy, and each refusal reason for real."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller import markers
from controller.vision import MarkerTracker, Refusal, TrackerLimits
from firmware_io.endoscope import CameraModel, Frame
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ImageOutlines, RenderedFrame, ScenePoses
from harness.scene import Scene

SCENE = Scene()
CAMERA = CameraModel()
T_CAMERA_WORLD = np.linalg.inv(SCENE.T_world_camera)


def _poses(q1: np.ndarray) -> ScenePoses:
    return ScenePoses.from_joints(SCENE, q1, park_joints(SCENE))


def _keydot_truth(poses: ScenePoses) -> np.ndarray:
    return T_CAMERA_WORLD @ poses.T_world_tool1 @ markers.T_TOOL1_KEYDOT


def _pose_error(T_true: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """Position (mm) and orientation (deg) error."""
    angle = np.degrees(Rotation.from_matrix(T_true[:3, :3].T @ T[:3, :3]).magnitude())
    return float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]) * 1e3), float(angle)


def _render(endoscope: EmulatedEndoscope, now: float, poses: ScenePoses, occluders: list | None = None) -> RenderedFrame:
    return endoscope.capture(now, poses, occluders or [])


@pytest.fixture(scope="module")
def endoscope() -> EmulatedEndoscope:
    return EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=5))


def test_unoccluded_board_and_keydot_poses_within_bounds(endoscope: EmulatedEndoscope) -> None:
    rng = np.random.default_rng(4)
    T_camera_task = T_CAMERA_WORLD @ SCENE.T_world_task
    board_errors, keydot_errors = [], []
    for k in range(25):
        poses = _poses(view_joints(rng, SCENE, max_tilt_deg=45.0))
        rendered = _render(endoscope, float(k), poses)
        if rendered.truth.keydot_hidden > 0.0 or rendered.truth.board_hidden > 0.0:
            continue
        result = MarkerTracker(CAMERA).process(rendered.frame, now=float(k))
        assert result.board_seen and result.keydot_seen and result.timestamp == float(k)
        assert result.board.corners >= 20 and result.board.reprojection_error < 0.3
        board_errors.append(_pose_error(T_camera_task, result.T_camera_task))
        keydot_errors.append(_pose_error(_keydot_truth(poses), result.T_camera_keydot))
    board, keydot = np.array(board_errors), np.array(keydot_errors)
    assert len(board) >= 15
    assert board[:, 0].max() < 0.5 and board[:, 1].max() < 0.2  # mm, deg
    assert np.median(keydot[:, 0]) < 0.5 and keydot[:, 0].max() < 2.0
    assert np.median(keydot[:, 1]) < 1.0


def test_prior_picks_the_right_one_of_two_keydot_poses(endoscope: EmulatedEndoscope) -> None:
    """Without a prior some near-head-on views flip; with the true pose as prior none do,
    and the prior does not move the pose (same position either way when both agree)."""
    rng = np.random.default_rng(9)
    flips_without, flips_with = 0, 0
    for k in range(40):
        poses = _poses(view_joints(rng, SCENE, max_tilt_deg=20.0))
        rendered = _render(endoscope, float(k), poses)
        if rendered.truth.keydot_hidden > 0.0:
            continue
        truth = _keydot_truth(poses)
        prior = truth.copy()
        prior[:3, :3] = prior[:3, :3] @ Rotation.from_rotvec([0.01, -0.01, 0.005]).as_matrix()  # a prior ~0.8 deg off
        free = MarkerTracker(CAMERA).process(rendered.frame).T_camera_keydot
        guided = MarkerTracker(CAMERA).process(rendered.frame, keydot_prior=prior).T_camera_keydot
        flips_without += _pose_error(truth, free)[1] > 5.0
        flips_with += _pose_error(truth, guided)[1] > 5.0
    assert flips_with == 0 and flips_without >= 1


def _board_window(outlines: ImageOutlines) -> np.ndarray:
    """Everything of the board but a 3 x 2-square window at its far corner, in the image."""
    w, h = markers.BOARD_SIZE
    s, m = markers.SQUARE_LENGTH, 0.003
    x0, y0 = w - 3 * s, h - 2 * s
    ring = [(-m, -m), (w + m, -m), (w + m, y0), (x0, y0), (x0, h + m), (-m, h + m)]
    return outlines.project_task(np.array([(x, y, 0.0) for x, y in ring]))


class _Cover:
    layer, color = "tissue", (120, 135, 200)

    def __init__(self, polygon) -> None:  # noqa: ANN001 (a callable of the outlines)
        self.polygon = polygon


def test_refusals_too_few_corners_and_reprojection(endoscope: EmulatedEndoscope) -> None:
    poses = _poses(view_joints(np.random.default_rng(1), SCENE))
    result = MarkerTracker(CAMERA).process(_render(endoscope, 0.0, poses, [_Cover(_board_window)]).frame)
    assert result.board.reason is Refusal.TOO_FEW_CORNERS and 0 < result.board.corners < 4
    assert not result.board_seen and result.T_camera_task is None
    strict = MarkerTracker(CAMERA, TrackerLimits(max_reprojection_px=0.001))
    result = strict.process(_render(endoscope, 1.0, poses).frame)
    assert result.board.reason is Refusal.REPROJECTION and result.board.reprojection_error > 0.001
    assert result.keydot.reason is Refusal.REPROJECTION


def test_refusals_frozen_and_stale_feed(endoscope: EmulatedEndoscope) -> None:
    poses = _poses(view_joints(np.random.default_rng(2), SCENE))
    tracker = MarkerTracker(CAMERA)
    first = _render(endoscope, 0.0, poses).frame
    assert tracker.process(first, now=0.0).board_seen
    again = tracker.process(first, now=0.01)  # the same frame handed over twice
    assert again.board.reason is Refusal.FROZEN and again.keydot.reason is Refusal.FROZEN
    # a camera that keeps sending the same picture under fresh numbers and stamps
    copy = Frame(image=first.image.copy(), timestamp=1 / 30, sequence=10**6)
    assert tracker.process(copy, now=1 / 30).board.reason is Refusal.FROZEN
    fresh = _render(endoscope, 2 / 30, poses).frame
    assert tracker.process(fresh, now=2 / 30).board_seen
    late = _render(endoscope, 3 / 30, poses).frame
    stale = tracker.process(late, now=3 / 30 + 0.2)
    assert stale.board.reason is Refusal.STALE and not stale.keydot_seen


def test_refusal_jump_then_recovery(endoscope: EmulatedEndoscope) -> None:
    rng = np.random.default_rng(3)
    q = view_joints(rng, SCENE, max_tilt_deg=40.0)
    far = q.copy()
    far[0] += 0.2  # yaw the arm: the keydot lands ~25 mm away
    tracker = MarkerTracker(CAMERA)
    assert tracker.process(_render(endoscope, 0.0, _poses(q)).frame, now=0.0).keydot_seen
    jumped = tracker.process(_render(endoscope, 1 / 30, _poses(far)).frame, now=1 / 30)
    assert jumped.keydot.reason is Refusal.JUMP and jumped.board_seen
    # a track older than jump_memory no longer judges: the new place is accepted
    later = tracker.process(_render(endoscope, 1.0, _poses(far)).frame, now=1.0)
    assert later.keydot_seen


def test_tracking_in_regions_agrees_with_full_frame_detection(endoscope: EmulatedEndoscope) -> None:
    q0 = view_joints(np.random.default_rng(6), SCENE, max_tilt_deg=40.0)
    tracked = MarkerTracker(CAMERA)
    for k in range(20):
        q = q0 + 0.01 * np.sin(k / 5) * np.ones(6)
        frame = _render(endoscope, k / 30, _poses(q)).frame
        a = tracked.process(frame, now=k / 30)
        b = MarkerTracker(CAMERA).process(replace(frame), now=k / 30)  # a fresh tracker searches the whole image
        assert a.board_seen == b.board_seen and a.keydot_seen == b.keydot_seen
        if a.keydot_seen:
            assert _pose_error(b.T_camera_keydot, a.T_camera_keydot)[0] < 0.2
            assert a.board.corners == b.board.corners
