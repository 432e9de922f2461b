"""Marker tracking: the task frame from the ChArUco board, PSM1's CHENA from its keydot.

`MarkerTracker.process(frame, now)` returns, stamped with the frame's capture time, the
board pose `T_camera_task` (with its ChArUco corner count and RMS reprojection error) and
the keydot pose `T_camera_keydot`, and whether each was seen: the two booleans the
confidence lambda needs. A pose is refused, with a `Refusal` reason, when fewer than 4
corners are found (or they are collinear), when its reprojection error is too large, or
when it jumps farther from the last accepted pose than the target could have moved. A
stale frame (older than `max_age` at `now`) or a frozen feed (sequence or timestamp not
moving on, or the same image again) means neither target is seen.

Both targets come from one ArUco pass (one dictionary): the board's markers go to
`CharucoDetector.detectBoard` for the chessboard corners, then `board.matchImagePoints`
and `solvePnP` (IPPE, refined by Levenberg-Marquardt); the keydot's four corners go to
`solvePnP` with SOLVEPNP_IPPE_SQUARE (refined likewise). To keep a frame within a few
milliseconds, the detector looks only at regions around last frame's detections and
falls back to the whole image when a target is not found there.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from controller import markers
from controller.marker_edges import refine_square
from firmware_io.endoscope import CameraModel, Frame


class Refusal(str, Enum):
    """Why a target counts as not seen in a frame (SEEN when it does)."""

    SEEN = "seen"
    NOT_FOUND = "not found"
    TOO_FEW_CORNERS = "fewer than 4 corners"
    COLLINEAR = "corners collinear"
    REPROJECTION = "reprojection error too large"
    JUMP = "implausible jump from the last pose"
    STALE = "stale frame"
    FROZEN = "frozen feed"


@dataclass(frozen=True)
class Observation:
    """One target in one frame: its pose in the camera frame when seen, else why not."""

    reason: Refusal
    T_camera_target: np.ndarray | None = None
    corners: int = 0
    reprojection_error: float = float("nan")  # RMS, px

    @property
    def seen(self) -> bool:
        return self.reason is Refusal.SEEN


@dataclass(frozen=True)
class VisionResult:
    timestamp: float  # capture time of the frame (s)
    sequence: int
    board: Observation
    keydot: Observation

    @property
    def board_seen(self) -> bool:
        return self.board.seen

    @property
    def keydot_seen(self) -> bool:
        return self.keydot.seen

    @property
    def T_camera_task(self) -> np.ndarray | None:
        return self.board.T_camera_target

    @property
    def T_camera_keydot(self) -> np.ndarray | None:
        return self.keydot.T_camera_target


@dataclass(frozen=True)
class TrackerLimits:
    """Acceptance limits; a jump is judged against floor + rate * time since the last pose."""

    max_reprojection_px: float = 1.0
    max_age: float = 0.1  # s
    jump_floor_m: float = 0.005
    jump_floor_rad: float = 0.10
    max_speed: float = 0.5  # m/s, an instrument or the endoscope moved by hand
    max_angular_speed: float = 6.0  # rad/s
    jump_memory: float = 0.5  # s; an older last pose no longer judges jumps
    roi_margin_px: int = 24


@dataclass
class _Track:
    T: np.ndarray
    timestamp: float
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 of the last detection, px


@dataclass(frozen=True)
class TrackerMemory:
    """A `MarkerTracker`'s state: the last accepted pose of each target and the last frame's fingerprint."""

    tracks: dict[str, _Track]
    last_frame: tuple[int, float, np.ndarray] | None


def _pose(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (rad) of the rotation between two orientations."""
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


def _box(points: np.ndarray) -> tuple[int, int, int, int]:
    p = points.reshape(-1, 2)
    return int(p[:, 0].min()), int(p[:, 1].min()), int(np.ceil(p[:, 0].max())), int(np.ceil(p[:, 1].max()))


class MarkerTracker:
    """Board and keydot poses per frame, with refusals; keeps the state jumps need."""

    def __init__(self, camera: CameraModel, limits: TrackerLimits | None = None) -> None:
        self.camera, self.limits = camera, limits or TrackerLimits()
        self.board = markers.make_board()
        self._board_ids = set(int(i) for i in self.board.getIds().ravel())
        params = cv2.aruco.DetectorParameters()
        # Two adaptive-threshold windows, about one and three marker bits (4 px at 640 x 480):
        # the default three cost half as much again and found no more ChArUco corners in
        # rendered frames; one window lost the far, foreshortened squares of the oblique view.
        # Corners: SUBPIX for the board's markers (ChArUco refines its own chessboard
        # corners); the keydot's are refined from its edges (marker_edges).
        small = max(3, 2 * round(2.5 * camera.width / 640) + 1)
        params.adaptiveThreshWinSizeMin, params.adaptiveThreshWinSizeMax = small, 3 * small
        params.adaptiveThreshWinSizeStep = 2 * small
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 2
        self._aruco = cv2.aruco.ArucoDetector(markers.board_dictionary(), params)
        self._charuco = cv2.aruco.CharucoDetector(self.board)
        self._keydot_points = markers.keydot_object_points()
        self._T_board_task = np.linalg.inv(markers.T_TASK_BOARD)
        self._tracks: dict[str, _Track] = {}
        self._last_frame: tuple[int, float, np.ndarray] | None = None

    # --- memory ---------------------------------------------------------------------
    def memory(self) -> TrackerMemory:
        """What the next frame's verdicts depend on besides the frame: cheap to keep (nothing in
        it is changed in place), so a caller that tracked frames ahead of time can go back."""
        return TrackerMemory(dict(self._tracks), self._last_frame)

    def restore(self, memory: TrackerMemory) -> None:
        self._tracks, self._last_frame = dict(memory.tracks), memory.last_frame

    # --- feed health ----------------------------------------------------------------
    def _feed_refusal(self, frame: Frame, now: float | None) -> Refusal | None:
        if now is not None and now - frame.timestamp > self.limits.max_age:
            return Refusal.STALE
        fingerprint = frame.image[::16, ::16].copy()
        last, self._last_frame = self._last_frame, (frame.sequence, frame.timestamp, fingerprint)
        if last is not None:
            sequence, timestamp, image = last
            if frame.sequence == sequence or frame.timestamp <= timestamp or np.array_equal(fingerprint, image):
                self._last_frame = (frame.sequence, max(frame.timestamp, timestamp), fingerprint)
                return Refusal.FROZEN
        return None

    def process(self, frame: Frame, now: float | None = None, keydot_prior: np.ndarray | None = None) -> VisionResult:
        """Detect both targets in `frame`; `now` (injected time) judges staleness.

        `keydot_prior`, a predicted `T_camera_keydot` (e.g. PSM1's kinematics through the
        registration), only picks which of the two poses a small square admits (see
        `_disambiguate`); the pose itself always comes from the image."""
        refusal = self._feed_refusal(frame, now)
        if refusal is not None:
            return VisionResult(frame.timestamp, frame.sequence, Observation(refusal), Observation(refusal))
        board_box, keydot_box = (self._search_box(name, frame) for name in ("board", "keydot"))
        found: dict[str, tuple] = {}
        if board_box is not None and keydot_box is not None:
            found.update(self._detect(frame, board_box, want_board=True))
            found.update(self._detect(frame, keydot_box, want_board=False))
        if "board" not in found or "keydot" not in found:
            found.update(self._detect(frame, (0, 0, frame.image.shape[1], frame.image.shape[0]), want_board=True))
        board = self._board_observation(frame, found.get("board"))
        keydot = self._keydot_observation(frame, found.get("keydot"), keydot_prior)
        return VisionResult(frame.timestamp, frame.sequence, board, keydot)

    # --- detection ------------------------------------------------------------------
    def _search_box(self, name: str, frame: Frame) -> tuple[int, int, int, int] | None:
        track = self._tracks.get(name)
        if track is None or frame.timestamp - track.timestamp > self.limits.jump_memory:
            return None
        x0, y0, x1, y1 = track.box
        m = self.limits.roi_margin_px + (x1 - x0 + y1 - y0) // 8
        h, w = frame.image.shape[:2]
        return max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, w), min(y1 + m, h)

    def _detect(self, frame: Frame, box: tuple[int, int, int, int], want_board: bool) -> dict[str, tuple]:
        """Markers in `box`; returns image-frame corners of the keydot and, when asked, the
        board's ChArUco corners and ids."""
        x0, y0, x1, y1 = box
        gray = cv2.cvtColor(frame.image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._aruco.detectMarkers(gray)
        out: dict[str, tuple] = {}
        if ids is None:
            return out
        ids = ids.ravel()
        offset = np.array([x0, y0], dtype=np.float32)
        keydot = [c for c, i in zip(corners, ids) if i == markers.KEYDOT_ID]
        if len(keydot) == 1:
            coarse = keydot[0].reshape(4, 2)
            refined = refine_square(gray, coarse, self.camera, (x0, y0), margin=markers.KEYDOT_MARGIN / markers.KEYDOT_LENGTH)
            out["keydot"] = (coarse + offset, refined)
        on_board = [k for k, i in enumerate(ids) if int(i) in self._board_ids]
        if want_board and on_board:
            board_corners = [corners[k] for k in on_board]
            board_ids = ids[on_board].reshape(-1, 1).astype(np.int32)
            ch_corners, ch_ids, _, _ = self._charuco.detectBoard(gray, markerCorners=board_corners, markerIds=board_ids)
            if ch_ids is not None and len(ch_ids) > 0:
                out["board"] = (ch_corners.reshape(-1, 1, 2) + offset, ch_ids)
            else:
                out["board"] = (np.empty((0, 1, 2), np.float32), np.empty((0, 1), np.int32))
        return out

    # --- poses ----------------------------------------------------------------------
    def _board_observation(self, frame: Frame, found: tuple | None) -> Observation:
        if found is None:
            return Observation(Refusal.NOT_FOUND)
        ch_corners, ch_ids = found
        n = len(ch_ids)
        if n < 4:
            return Observation(Refusal.TOO_FEW_CORNERS, corners=n)
        if self.board.checkCharucoCornersCollinear(ch_ids):
            return Observation(Refusal.COLLINEAR, corners=n)
        obj, img = self.board.matchImagePoints(ch_corners, ch_ids)
        ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, self.camera.K, self.camera.dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            return Observation(Refusal.NOT_FOUND, corners=n)
        return self._accept(frame, "board", obj, img, rvecs[0], tvecs[0], self._T_board_task, n, self.camera.dist, img)

    def _keydot_observation(self, frame: Frame, found: tuple | None, prior: np.ndarray | None) -> Observation:
        """Pose from the edge-refined corners (undistorted pixels) when the edges were found,
        else from ArUco's corners with the distortion model."""
        if found is None:
            return Observation(Refusal.NOT_FOUND)
        coarse, refined = found
        if refined is not None:
            img, dist = refined.reshape(4, 1, 2), None
        else:
            img, dist = coarse.reshape(4, 1, 2).astype(np.float64), self.camera.dist
        obj = self._keydot_points.reshape(4, 1, 3)
        ok, rvecs, tvecs, errors = cv2.solvePnPGeneric(obj, img, self.camera.K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            return Observation(Refusal.NOT_FOUND, corners=4)
        best = self._disambiguate(frame, rvecs, errors.ravel(), prior)
        return self._accept(frame, "keydot", obj, img, rvecs[best], tvecs[best], None, 4, dist, coarse)

    def _disambiguate(self, frame: Frame, rvecs: tuple, errors: np.ndarray, prior: np.ndarray | None) -> int:
        """A 25 px square has two poses that fit its corners almost equally (the sign of its
        tilt); at this size 0.05 px of corner noise can favour the wrong one. Among the
        poses within the reprojection limit, take the one nearest in orientation to the
        prior, or else to a recent track; with neither, the smaller reprojection error."""
        track = self._tracks.get("keydot")
        if prior is not None:
            reference = np.asarray(prior, dtype=float)[:3, :3]
        elif track is not None and frame.timestamp - track.timestamp <= self.limits.jump_memory:
            reference = track.T[:3, :3]
        else:
            return int(np.argmin(errors))
        candidates = [k for k in range(len(rvecs)) if errors[k] <= self.limits.max_reprojection_px]
        if len(candidates) < 2:
            return int(np.argmin(errors))
        return min(candidates, key=lambda k: _angle(reference, cv2.Rodrigues(rvecs[k])[0]))

    def _accept(self, frame: Frame, name: str, obj: np.ndarray, img: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
                T_target_out: np.ndarray | None, n: int, dist: np.ndarray | None, image_points: np.ndarray) -> Observation:
        """Refine, check reprojection and jump, and keep an accepted pose as the new track
        (its search box from `image_points`, in image pixels)."""
        K = self.camera.K
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec.copy(), tvec.copy())
        projected = cv2.projectPoints(obj, rvec, tvec, K, dist)[0].reshape(-1, 2)
        rms = float(np.sqrt(np.mean(np.sum((projected - img.reshape(-1, 2)) ** 2, axis=1))))
        T = _pose(rvec, tvec)
        if T_target_out is not None:
            T = T @ T_target_out
        if not rms <= self.limits.max_reprojection_px:
            return Observation(Refusal.REPROJECTION, corners=n, reprojection_error=rms)
        track = self._tracks.get(name)
        if track is not None and self._jumped(track, T, frame.timestamp):
            return Observation(Refusal.JUMP, corners=n, reprojection_error=rms)
        self._tracks[name] = _Track(T, frame.timestamp, _box(image_points))
        return Observation(Refusal.SEEN, T, n, rms)

    def _jumped(self, track: _Track, T: np.ndarray, timestamp: float) -> bool:
        dt = timestamp - track.timestamp
        if dt > self.limits.jump_memory:
            return False
        lim = self.limits
        moved = float(np.linalg.norm(T[:3, 3] - track.T[:3, 3]))
        turned = _angle(track.T[:3, :3], T[:3, :3])
        return moved > lim.jump_floor_m + lim.max_speed * dt or turned > lim.jump_floor_rad + lim.max_angular_speed * dt
