"""The endoscope's setup in the lab: intrinsics from ChArUco views, T_camera_psm1 from poses.

A lab runs both once per setup (`ciac-harness camera calibrate` and `camera register`);
their files are what a bench file's `camera` section reads: the calibration file
(`controller.calibration_file`) for `calibration_file`, and the registration's `T_camera_psm1`.

Calibration: the phantom's ChArUco board (controller.markers) held at a dozen or more
poses across the view; OpenCV's `CharucoDetector` finds its chessboard corners and
`cv2.calibrateCamera` fits the pinhole model and the k1 k2 p1 p2 k3 distortion.

Board: the suture pad's pose in the endoscope (`T_camera_task`, the bench's `task` section)
from one image in which the tracker sees the ChArUco board.

Registration: PSM1 held still at N poses with the keydot in view; each pose is an
endoscope image and the PSM's measured joints. The tracker (controller.vision) gives the
keydot in the camera, the kinematics give it in the PSM1 base, and
`controller.registration.register` fits the fixed transform between them.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from controller import markers
from controller.calibration_file import read_calibration
from controller.registration import Registration, keydot_in_psm1, register
from controller.vision import MarkerTracker
from firmware_io.endoscope import CameraModel, Frame

#: a view with fewer ChArUco corners adds too little to the fit and is left out
MIN_CORNERS = 8
#: views needed for a calibration that constrains the focal length and the distortion
MIN_VIEWS = 5


class SetupError(ValueError):
    """Views that cannot give a calibration or a registration; the message says why."""


@dataclass(frozen=True)
class Calibration:
    camera: CameraModel
    rms_px: float  # reprojection error over every corner used
    views_used: int
    views_refused: int


def _board_points(detector: cv2.aruco.CharucoDetector, board: cv2.aruco.CharucoBoard,
                  image: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points, image points) of one view's ChArUco corners, or None with too few."""
    corners, ids, _, _ = detector.detectBoard(image)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    objects, pixels = board.matchImagePoints(corners, ids)
    return objects.astype(np.float32), pixels.astype(np.float32)


def calibrate(images: Sequence[np.ndarray]) -> Calibration:
    """The camera model that best explains the board's corners in `images` (all one size)."""
    if not images:
        raise SetupError("no images to calibrate from")
    height, width = images[0].shape[:2]
    board = markers.make_board()
    detector = cv2.aruco.CharucoDetector(board)
    objects, pixels = [], []
    for index, image in enumerate(images):
        if image.shape[:2] != (height, width):
            raise SetupError(f"image {index} is {image.shape[1]}x{image.shape[0]}, the first {width}x{height}")
        found = _board_points(detector, board, image)
        if found is not None:
            objects.append(found[0])
            pixels.append(found[1])
    if len(objects) < MIN_VIEWS:
        raise SetupError(f"the board showed {MIN_CORNERS} or more corners in {len(objects)} of {len(images)} "
                         f"images; a calibration needs {MIN_VIEWS} such views at different tilts")
    rms, K, dist, _, _ = cv2.calibrateCamera(objects, pixels, (width, height), None, None)
    camera = CameraModel(width=width, height=height, K=K, dist=np.asarray(dist, dtype=float).ravel()[:5])
    return Calibration(camera, float(rms), len(objects), len(images) - len(objects))


def camera_from_file(path: Path) -> CameraModel:
    """The camera model of a calibration file (`controller.calibration_file`); SetupError if it has none."""
    try:
        K, dist, size = read_calibration(path)
    except ValueError as error:
        raise SetupError(str(error)) from None
    width, height = size or (CameraModel().width, CameraModel().height)
    return CameraModel(width=width, height=height, K=K, dist=dist)


@dataclass(frozen=True)
class PoseView:
    """PSM1 held still: the endoscope's image and the arm's measured joints (6, rad and m)."""

    image: np.ndarray
    joints: np.ndarray


def register_views(views: Sequence[PoseView], camera: CameraModel) -> tuple[Registration, int]:
    """T_camera_psm1 from the views where the tracker saw the keydot, and how many it missed."""
    tracker = MarkerTracker(camera)
    seen, kinematic = [], []
    for index, view in enumerate(views):
        # one second apart, so that no frame is taken for a frozen repeat of the one before
        result = tracker.process(Frame(image=view.image, timestamp=float(index), sequence=index), now=float(index))
        if result.keydot_seen:
            seen.append(result.T_camera_keydot)
            kinematic.append(keydot_in_psm1(np.asarray(view.joints, dtype=float)))
    if len(seen) < 3:
        raise SetupError(f"the keydot was seen in {len(seen)} of {len(views)} views; a registration needs 3 or more "
                         "(10 to 30 spread over the workspace are usual)")
    return register(seen, kinematic), len(views) - len(seen)


def board_pose(image: np.ndarray, camera: CameraModel) -> np.ndarray:
    """T_camera_task of the suture pad in `image`: the tracker's ChArUco board pose."""
    result = MarkerTracker(camera).process(Frame(image=image, timestamp=0.0, sequence=0), now=0.0)
    if not result.board_seen:
        raise SetupError(f"the ChArUco board is not seen in the image ({result.board.reason})")
    return result.T_camera_task
