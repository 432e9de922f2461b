"""A lock-step run in Foxglove's well-known schemas: frames, endoscope images, detections,
the scene and the event log, so the 3D, Image and Log panels show a run.

- `/tf` (`foxglove.FrameTransforms`): world -> camera, task, psm1_base, psm2_base (the
  remote centres); psmN_base -> psmN_tool (ground truth, pybullet) and
  psmN_tool_measured (forward kinematics of the measured joints); camera -> task_seen
  (the board pose the tracker accepted). Composing world -> psmN_base -> psmN_tool gives
  the ground-truth tool pose.
- `/endoscope/image` (`CompressedImage`, JPEG, frame `camera`) at `image_rate` Hz of
  capture time, and `/endoscope/annotations` (`ImageAnnotations`, stamped with the
  frame's capture time) once the controller's tracker has seen a recorded frame: the
  ChArUco corners and the keydot outline reprojected at the poses it accepted, and its
  verdict on each target (the refusal reason when it refused; also in its metadata, with
  the frame's capture time in ns, for `harness.report_pictures`).
- `/scene` (`SceneUpdate`, task frame): the phantom, the wound, the entry points, once at
  the start; `/scene/needle` the needle with every recorded tick of a suture.
- `/log` (`Log`): every event of `/events`, as it happens.
"""
from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from foxglove import messages as fm
from scipy.spatial.transform import Rotation

from controller import kinematics, markers
from controller.vision import VisionResult
from firmware_io.endoscope import CameraModel, Frame
from firmware_io.psm_bus import PsmNotReady
from harness.emulators.endoscope import EndoscopeConfig
from harness.recording import Recorder
from harness.lockstep.rig import ARMS, Rig
from harness.scene import Scene

JPEG_QUALITY = 80  # about 20 kB a 640 x 480 frame: a 15-minute run at 10 Hz stays near 200 MB
_GREEN, _RED, _YELLOW = fm.Color(r=0.1, g=0.9, b=0.2, a=1.0), fm.Color(r=1.0, g=0.2, b=0.2, a=1.0), fm.Color(r=1.0, g=0.85, b=0.1, a=1.0)
_LEVELS = {"FAULT": fm.LogLevel.Error, "HOLD": fm.LogLevel.Warning}


def stamp(t: float) -> fm.Timestamp:
    ns = round(t * 1e9)
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def transform(t: float, parent: str, child: str, T: np.ndarray) -> fm.FrameTransform:
    """`T` (4x4, parent from child) as a Foxglove frame transform at `t` s."""
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    p = T[:3, 3]
    return fm.FrameTransform(timestamp=stamp(t), parent_frame_id=parent, child_frame_id=child,
                             translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                             rotation=fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))


def _point3(p) -> fm.Point3:
    return fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _pose(p=(0.0, 0.0, 0.0)) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                   orientation=fm.Quaternion(w=1.0))


def log_message(event: dict) -> fm.Log:
    """One `/events` entry as a Foxglove log line (FAULT an error, HOLD a warning)."""
    level = _LEVELS.get(event["detail"].split(":")[0], fm.LogLevel.Info)
    name = "run" if event["arm"] is None else f"psm{event['arm']}"
    return fm.Log(timestamp=stamp(event["time"]), level=level, message=f"{event['kind']}: {event['detail']}", name=name)


def static_scene(t: float, config: EndoscopeConfig) -> fm.SceneUpdate:
    """The phantom (a 4 mm slab under the task plane), the wound line and the entry points."""
    (ax, ay), (bx, by) = config.phantom
    phantom = fm.SceneEntity(timestamp=stamp(t), frame_id="task", id="phantom", cubes=[fm.CubePrimitive(
        pose=_pose(((ax + bx) / 2, (ay + by) / 2, -0.002)), size=fm.Vector3(x=bx - ax, y=by - ay, z=0.004),
        color=fm.Color(r=0.85, g=0.63, b=0.59, a=0.8))])
    (wx0, wy0), (wx1, wy1) = config.wound
    wound = fm.SceneEntity(timestamp=stamp(t), frame_id="task", id="wound", lines=[fm.LinePrimitive(
        pose=_pose(), thickness=0.001, points=[_point3((wx0, wy0, 0.0005)), _point3((wx1, wy1, 0.0005))],
        color=fm.Color(r=0.6, g=0.1, b=0.15, a=1.0))])
    entries = fm.SceneEntity(timestamp=stamp(t), frame_id="task", id="entry_points", spheres=[
        fm.SpherePrimitive(pose=_pose((x, y, 0.0)), size=fm.Vector3(x=0.003, y=0.003, z=0.003),
                           color=fm.Color(r=0.16, g=0.27, b=0.6, a=1.0)) for x, y in config.entry_points])
    return fm.SceneUpdate(entities=[phantom, wound, entries])


def needle_scene(t: float, body_task: np.ndarray) -> fm.SceneUpdate:
    return fm.SceneUpdate(entities=[fm.SceneEntity(timestamp=stamp(t), frame_id="task", id="needle", lines=[
        fm.LinePrimitive(pose=_pose(), thickness=0.0006, points=[_point3(p) for p in body_task],
                         color=fm.Color(r=0.8, g=0.8, b=0.85, a=1.0))])])


@functools.cache
def _charuco_corners_task() -> np.ndarray:
    """The board's chessboard corners in the task frame (N x 3)."""
    board = np.asarray(markers.make_board().getChessboardCorners(), dtype=float).reshape(-1, 3)
    return (markers.T_TASK_BOARD[:3, :3] @ board.T).T + markers.T_TASK_BOARD[:3, 3]


def detections(seen: VisionResult, camera: CameraModel) -> fm.ImageAnnotations:
    """What the tracker made of one frame: board corners and keydot outline where it put them,
    and its verdict on each target."""
    t = stamp(seen.timestamp)
    points, texts = [], []
    T_task = seen.T_camera_task
    if T_task is not None:
        corners = (T_task[:3, :3] @ _charuco_corners_task().T).T + T_task[:3, 3]
        points.append(fm.PointsAnnotation(timestamp=t, type=fm.PointsAnnotationType.Points, thickness=4.0,
                                          points=[fm.Point2(x=float(u), y=float(v)) for u, v in camera.project(corners)],
                                          outline_color=_GREEN))
    T_keydot = seen.T_camera_keydot
    if T_keydot is not None:
        square = markers.keydot_object_points()
        pixels = camera.project((T_keydot[:3, :3] @ square.T).T + T_keydot[:3, 3])
        points.append(fm.PointsAnnotation(timestamp=t, type=fm.PointsAnnotationType.LineLoop, thickness=2.0,
                                          points=[fm.Point2(x=float(u), y=float(v)) for u, v in pixels],
                                          outline_color=_YELLOW))
    for row, (name, seen_target) in enumerate((("board", seen.board), ("keydot", seen.keydot))):
        verdict = (f"{name}: seen, {seen_target.corners} corners, {seen_target.reprojection_error:.2f} px"
                   if seen_target.seen else f"{name}: {seen_target.reason.value}")
        texts.append(fm.TextAnnotation(timestamp=t, position=fm.Point2(x=8.0, y=20.0 + 22.0 * row), text=verdict,
                                       font_size=16.0, text_color=_GREEN if seen_target.seen else _RED,
                                       background_color=fm.Color(a=0.6)))
    metadata = [fm.KeyValuePair(key="capture_ns", value=str(round(seen.timestamp * 1e9))),
                fm.KeyValuePair(key="board", value=seen.board.reason.value),
                fm.KeyValuePair(key="keydot", value=seen.keydot.reason.value)]
    return fm.ImageAnnotations(points=points, texts=texts, metadata=metadata)


class RunChannels:
    """Writes the channels of the module docstring for one run into its recorder."""

    def __init__(self, recorder: Recorder, scene: Scene, rig: Rig, config: EndoscopeConfig, image_rate: float) -> None:
        if not (math.isfinite(image_rate) and image_rate >= 0):
            raise ValueError(f"image rate must be a finite number of Hz >= 0, got {image_rate!r}")
        self.recorder, self.scene, self.rig, self.config = recorder, scene, rig, config
        self.image_rate = image_rate
        self._next_image = 0.0
        self._imaged: set[int] = set()  # sequence numbers of the frames recorded
        self._annotated: int | None = None

    def start(self, now: float) -> None:
        self.recorder.foxglove("/scene", now, static_scene(now, self.config))

    def frame(self, now: float, frame: Frame) -> None:
        """A rendered frame: recorded when `image_rate` says one is due."""
        if self.image_rate <= 0 or frame.timestamp < self._next_image - 1e-9:
            return
        self._next_image = (math.floor(frame.timestamp * self.image_rate + 1e-6) + 1) / self.image_rate
        ok, jpeg = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self.recorder.foxglove("/endoscope/image", now, fm.CompressedImage(
                timestamp=stamp(frame.timestamp), frame_id="camera", data=jpeg.tobytes(), format="jpeg"))
            self._imaged.add(frame.sequence)

    def tick(self, now: float) -> None:
        """Frames of this tick, and the tracker's verdict on a recorded frame it has newly seen."""
        scene, rig = self.scene, self.rig
        frames = [transform(now, "world", "camera", scene.T_world_camera),
                  transform(now, "world", "task", scene.T_world_task)]
        for arm in ARMS:
            T_world_base = scene.T_world_psm(arm)
            frames.append(transform(now, "world", f"psm{arm}_base", T_world_base))
            frames.append(transform(now, f"psm{arm}_base", f"psm{arm}_tool",
                                     np.linalg.inv(T_world_base) @ rig.T_world_tip(arm)))
            try:
                js = rig.controller.links[arm].psm.measured_js()
                frames.append(transform(now, f"psm{arm}_base", f"psm{arm}_tool_measured",
                                         kinematics.forward(np.asarray(js.position, dtype=float))))
            except PsmNotReady:
                pass
        camera = rig.controller.camera
        seen = camera.latest if camera is not None else None
        if seen is not None and seen.T_camera_task is not None:
            frames.append(transform(now, "camera", "task_seen", seen.T_camera_task))
        self.recorder.foxglove("/tf", now, fm.FrameTransforms(transforms=frames))
        if seen is not None and seen.sequence != self._annotated and seen.sequence in self._imaged:
            self._annotated = seen.sequence
            self._imaged = {s for s in self._imaged if s > seen.sequence}
            self.recorder.foxglove("/endoscope/annotations", now, detections(seen, camera.tracker.camera))

    def needle(self, now: float, body_task: np.ndarray) -> None:
        self.recorder.foxglove("/scene/needle", now, needle_scene(now, body_task))
