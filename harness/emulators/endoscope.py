"""The emulated endoscope: real images of the phantom, the markers and both instruments.

Each frame is drawn with OpenCV from the known camera model and the ground-truth poses
(the runner takes them from the pybullet PSM world): the phantom with its ChArUco board,
wound line and entry points (a static layer, cached while the camera and the task frame
stay put), then, far to near, the instrument shafts (below their RCM: the body wall hides
the rest), wrists and jaws as projected cylinders, the keydot plate on PSM1's CHENA and the
pieces of any scene occluders (the suture needle), then any front occluders. The camera's lens
distortion is applied geometrically while drawing (see `endoscope_draw`), so the image
is what the calibrated camera would see. Image effects: exposure gain, Gaussian blur
(the static layer once, the keydot's region every frame; instrument edges are
anti-aliased), and Gaussian sensor noise of `noise_sigma` grey levels.

The noise comes from a bank drawn once from the seed (four fields taller than the frame);
each frame adds a slice chosen by a generator seeded with (seed, sequence). That keeps a
frame near 1 ms and makes a frame a pure function of seed, sequence, time and poses:
the same seed gives byte-identical frames. Alongside every frame the emulator reports
the ground truth of what did not show (`FrameTruth`), measured on the drawn polygons.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import cv2
import numpy as np
from pydantic import ConfigDict, Field

from controller import kinematics, markers
from firmware_io.endoscope import CameraModel, Frame, NewestFrame
from harness.emulators.endoscope_draw import (
    NEAR_PLANE, PlanarTexture, UndistortLookup, clip_polygon, clip_segment, cylinder_outline, fill, hidden_fraction, polyline,
    sample_edges,
)
from harness.scene import Scene
from harness.schema import FileModel

_Point2 = tuple[float, float]
_NOISE_FIELDS, _NOISE_ROWS = 4, 128
_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # a printed image's frame (y down) from an OpenCV marker frame (y up)
# BGR colours
TISSUE, TABLE, WOUND, ENTRY = (150, 160, 215), (45, 50, 55), (60, 50, 150), (150, 70, 40)
SHAFT, WRIST, JAW, PLATE_BACK = (58, 60, 64), (150, 150, 155), (95, 95, 100), (190, 190, 185)
PRINT_BLACK, PRINT_WHITE = 25, 235


class EndoscopeConfig(FileModel):
    """Rate, image effects and the marked phantom; documented defaults."""

    model_config = ConfigDict(frozen=True)

    rate_hz: float = Field(30.0, gt=0.0)
    noise_sigma: float = Field(2.0, ge=0.0, description="sensor noise, grey levels (1 sigma)")
    blur_sigma: float = Field(0.6, ge=0.0, description="optical blur, px (0: none)")
    exposure: float = Field(1.0, gt=0.0, description="gain on the scene's radiance")
    seed: int = Field(0, ge=0, description="of the sensor noise")
    wound: tuple[_Point2, _Point2] = Field(((0.015, -0.02), (0.085, -0.02)), description="task frame, m")
    entry_points: list[_Point2] = Field([(0.065, -0.02), (0.050, -0.02), (0.035, -0.02), (0.020, -0.02)])
    phantom: tuple[_Point2, _Point2] = Field(((-0.10, -0.12), (0.30, 0.12)), description="task-frame corners, m")


@dataclass(frozen=True)
class ScenePoses:
    """Ground truth at capture time, world frame: the task frame, both tool tips and
    both remote centres of motion (where each shaft passes)."""

    T_world_task: np.ndarray
    T_world_tool1: np.ndarray
    T_world_tool2: np.ndarray
    rcm1: np.ndarray
    rcm2: np.ndarray

    @classmethod
    def of_tools(cls, scene: Scene, T_world_tool1: np.ndarray, T_world_tool2: np.ndarray) -> "ScenePoses":
        """Both tool tips' poses (pybullet's ground truth) with the scene's task frame and remote centres."""
        return cls(scene.T_world_task, T_world_tool1, T_world_tool2, scene.T_world_psm(1)[:3, 3],
                   scene.T_world_psm(2)[:3, 3])

    @classmethod
    def from_joints(cls, scene: Scene, q1: np.ndarray, q2: np.ndarray) -> "ScenePoses":
        """Poses from true joint values through the kinematics (tests and offline tools)."""
        return cls.of_tools(scene, scene.T_world_psm(1) @ kinematics.forward(q1),
                            scene.T_world_psm(2) @ kinematics.forward(q2))


@dataclass(frozen=True)
class FrameTruth:
    """What the emulator knows about a frame: the fraction of the board and of the keydot
    that did not show (covered, outside the image, or facing away), the keydot's tilt
    from the line of sight, and the feed faults it suffered."""

    sequence: int
    timestamp: float
    board_hidden: float
    keydot_hidden: float
    keydot_tilt_deg: float
    dropped: bool = False
    frozen: bool = False
    faults: tuple[str, ...] = ()


@dataclass(frozen=True)
class RenderedFrame:
    frame: Frame | None  # None when the feed dropped it
    truth: FrameTruth


@dataclass
class ImageOutlines:
    """Where the targets landed in this frame (pixels), for occluders that cover them."""

    camera: CameraModel
    T_camera_task: np.ndarray
    board: np.ndarray
    keydot: np.ndarray | None
    now: float
    view: tuple[float, float, float] = (NEAR_PLANE, np.inf, np.inf)  # near plane (m) and view pyramid of `clip_segment`

    def to_camera(self, points_task: np.ndarray) -> np.ndarray:
        """Task-frame points (N x 3) in the camera frame."""
        return (self.T_camera_task[:3, :3] @ np.asarray(points_task, float).T).T + self.T_camera_task[:3, 3]

    def project_task(self, points_task: np.ndarray) -> np.ndarray:
        """Pixels of task-frame points (N x 3) lying in front of the camera."""
        return self.camera.project(self.to_camera(points_task))


class Occluder(Protocol):
    """Something between the camera and the scene: `layer` "tissue" lies on the phantom
    (under the instruments), "front" covers everything."""

    layer: Literal["tissue", "front"]
    color: tuple[int, int, int]

    def polygon(self, outlines: ImageOutlines) -> np.ndarray | None: ...


class SceneOccluder(Protocol):
    """Something among the instruments (the needle in a jaw): each of its pieces, a pixel
    polygon with its camera-frame depth, is drawn in depth order with the instrument parts
    (its colour takes the exposure like theirs) and hides the keydot when nearer than it."""

    layer: Literal["scene"]
    color: tuple[int, int, int]

    def pieces(self, outlines: ImageOutlines) -> list[tuple[float, np.ndarray]]: ...


@dataclass
class _Item:
    depth: float
    polygon: np.ndarray
    color: tuple[int, int, int] | None = None  # None: the keydot texture
    name: str = ""
    T_camera_plane: np.ndarray | None = field(default=None, repr=False)


class EmulatedEndoscope:
    """Renders frames at `config.rate_hz` from ground-truth poses; also a `FrameSource`."""

    def __init__(self, camera: CameraModel, T_world_camera: np.ndarray, config: EndoscopeConfig | None = None) -> None:
        self.camera, self.config = camera, config or EndoscopeConfig()
        self.T_camera_world = np.linalg.inv(np.asarray(T_world_camera, dtype=float))
        self._lookup = UndistortLookup(camera)
        K = camera.K  # geometry is clipped to the near plane and 1.5 times the view (normalised half-extents)
        self._view = (NEAR_PLANE, 1.5 * max(K[0, 2], camera.width - K[0, 2]) / K[0, 0],
                      1.5 * max(K[1, 2], camera.height - K[1, 2]) / K[1, 1])
        gain = self.config.exposure
        self._colors = {c: tuple(min(255, round(v * gain)) for v in c) for c in (SHAFT, WRIST, JAW, PLATE_BACK)}
        self._board = PlanarTexture(self._print(markers.make_board().generateImage((64 * markers.BOARD_SQUARES[0], 64 * markers.BOARD_SQUARES[1]))),
                                    (0.0, 0.0), markers.SQUARE_LENGTH / 64)
        h = markers.KEYDOT_LENGTH / 2 + markers.KEYDOT_MARGIN
        cells = 32 * 6  # 4 x 4 bits and their black border, 32 texels a cell
        keydot = cv2.aruco.generateImageMarker(markers.board_dictionary(), markers.KEYDOT_ID, cells)
        pad = round(32 * markers.KEYDOT_MARGIN / (markers.KEYDOT_LENGTH / 6))
        plate = cv2.copyMakeBorder(keydot, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
        # the static layer (board included) takes the exposure as a whole; the keydot is drawn per frame
        self._keydot = PlanarTexture(self._print(plate, gain), (-h, -h), 2 * h / (cells + 2 * pad))
        rng = np.random.default_rng(self.config.seed)
        shape = (_NOISE_FIELDS, camera.height + _NOISE_ROWS, camera.width, 3)
        noise = np.rint(rng.standard_normal(shape, dtype=np.float32) * self.config.noise_sigma)
        self._noise_up = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-noise, 0, 255).astype(np.uint8)
        self._static_key: bytes | None = None
        self._static: np.ndarray | None = None
        self._next_index = 0
        self.sequence = 0
        self._newest = NewestFrame()

    @staticmethod
    def _print(gray: np.ndarray, gain: float = 1.0) -> np.ndarray:
        """A black-and-white print as it reflects: ink and paper levels, times `gain`."""
        level = (PRINT_BLACK + (PRINT_WHITE - PRINT_BLACK) * (gray.astype(np.float32) / 255.0)) * gain
        return cv2.cvtColor(np.clip(level, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)

    # --- schedule and FrameSource -------------------------------------------------
    def due(self, now: float) -> bool:
        """True when a frame is due at `now` (frame k at k / rate_hz)."""
        return now >= self._next_index / self.config.rate_hz - 1e-9

    def capture(self, now: float, poses: ScenePoses, occluders: Sequence[Occluder | SceneOccluder] = ()) -> RenderedFrame:
        """Render the frame due at `now`, keep it for `read()`, and move the schedule on."""
        rendered = self.render(now, poses, occluders)
        self._advance(now)
        self._newest.offer(rendered.frame)
        return rendered

    def skip(self, now: float) -> RenderedFrame:
        """Spend the sequence number of the frame due at `now` without drawing it (a feed
        fault lost it); its truth says nothing showed."""
        truth = FrameTruth(self.sequence, float(now), 1.0, 1.0, float("nan"))
        self.sequence += 1
        self._advance(now)
        return RenderedFrame(None, truth)

    def _advance(self, now: float) -> None:
        self._next_index = int(np.floor(now * self.config.rate_hz + 1e-6)) + 1

    def read(self) -> Frame | None:
        return self._newest.take()

    # --- rendering ------------------------------------------------------------------
    def _static_layer(self, T_camera_task: np.ndarray) -> np.ndarray:
        key = T_camera_task.tobytes()
        if key != self._static_key:
            cfg, cam = self.config, self.camera
            image = np.empty((cam.height, cam.width, 3), np.uint8)
            image[:] = TABLE
            to_camera = lambda pts: (T_camera_task[:3, :3] @ pts.T).T + T_camera_task[:3, 3]  # noqa: E731
            project = lambda pts: cam.project(to_camera(pts))  # noqa: E731
            (ax, ay), (bx, by) = cfg.phantom
            phantom = np.array([[ax, ay, 0], [bx, ay, 0], [bx, by, 0], [ax, by, 0]], float)
            visible = clip_polygon(to_camera(phantom), *self._view)
            if visible is not None:  # the parts of the phantom far outside the view are not drawn
                fill(image, cam.project(sample_edges(visible, 16)), TISSUE)
            T_camera_board = T_camera_task @ markers.T_TASK_BOARD
            self._board_px = project(sample_edges(markers.board_outline_task(), 8))
            self._board.draw(image, self._lookup, T_camera_board, self._board_px, self._board_px[::8])
            (wx0, wy0), (wx1, wy1) = cfg.wound
            wound = clip_segment(*to_camera(np.array([[wx0, wy0, 0.0], [wx1, wy1, 0.0]])), *self._view)
            if wound is not None:
                t = np.linspace(0.0, 1.0, 16)[:, None]
                polyline(image, cam.project(wound[0] + t * (wound[1] - wound[0])), WOUND, 2)
            for x, y in cfg.entry_points:
                u, v = project(np.array([[x, y, 0.0]]))[0]
                cv2.circle(image, (round(u * 16), round(v * 16)), 40, ENTRY, -1, cv2.LINE_AA, 4)
            if cfg.blur_sigma > 0:
                image = cv2.GaussianBlur(image, (0, 0), cfg.blur_sigma)
            if cfg.exposure != 1.0:
                image = cv2.convertScaleAbs(image, alpha=cfg.exposure)
            self._static, self._static_key = image, key
        return self._static

    def _tool_items(self, T_camera_tool: np.ndarray, rcm: np.ndarray) -> list[_Item]:
        """Shaft (from the RCM, where the body wall hides the rest, to the wrist), wrist and
        jaws of one instrument."""
        tip, z = T_camera_tool[:3, 3], T_camera_tool[:3, 2]
        axis = tip - rcm
        axis /= np.linalg.norm(axis)
        wrist = tip - 0.009 * axis
        outlines, colors = [], []
        for A, B, radius, color, samples in ((rcm, wrist, 0.004, SHAFT, 6), (wrist, tip, 0.0025, WRIST, 2),
                                             (tip, tip + 0.010 * z, 0.0012, JAW, 2)):
            clipped = clip_segment(A, B, *self._view)
            if clipped is not None:
                outlines.append(cylinder_outline(*clipped, radius, samples))
                colors.append(self._colors[color])
        if not outlines:
            return []
        pixels = self.camera.project(np.concatenate(outlines))
        items, start = [], 0
        for outline, color in zip(outlines, colors):
            items.append(_Item(float(outline[:, 2].mean()), pixels[start:start + len(outline)], color))
            start += len(outline)
        return items

    def _keydot_item(self, T_camera_keydot: np.ndarray) -> tuple[_Item, np.ndarray, float] | None:
        T_camera_print = T_camera_keydot @ _FLIP
        corners = (T_camera_print[:3, :3] @ self._keydot.outline().T).T + T_camera_print[:3, 3]
        if np.any(corners[:, 2] < NEAR_PLANE):
            return None
        marker = markers.keydot_object_points()
        marker_px = self.camera.project((T_camera_keydot[:3, :3] @ marker.T).T + T_camera_keydot[:3, 3])
        centre = T_camera_keydot[:3, 3]
        facing = -float(T_camera_keydot[:3, 2] @ centre) / float(np.linalg.norm(centre))
        tilt = float(np.degrees(np.arccos(np.clip(facing, -1.0, 1.0))))
        plate_px = self.camera.project(corners)
        if facing <= 0.0:
            return _Item(float(corners[:, 2].mean()), plate_px, self._colors[PLATE_BACK]), marker_px, tilt
        return _Item(float(corners[:, 2].mean()), plate_px, None, "keydot", T_camera_print), marker_px, tilt

    def render(self, now: float, poses: ScenePoses, occluders: Sequence[Occluder | SceneOccluder] = ()) -> RenderedFrame:
        """One frame at `now` (its capture time) from the ground-truth `poses`, numbered with the next sequence."""
        rendered = self.draw(now, poses, occluders, self.sequence)
        self.sequence += 1
        return rendered

    def draw(self, now: float, poses: ScenePoses, occluders: Sequence[Occluder | SceneOccluder], sequence: int) -> RenderedFrame:
        """Frame `sequence` at `now`, leaving the schedule and the sequence alone (`FaultyEndoscope.draw`:
        the numbers are spent when a frame is planned, possibly in another process)."""
        cam = self.camera
        T_camera_task = self.T_camera_world @ poses.T_world_task
        image = self._static_layer(T_camera_task).copy()
        R, t = self.T_camera_world[:3, :3], self.T_camera_world[:3, 3]
        tool1_parts = self._tool_items(self.T_camera_world @ poses.T_world_tool1, R @ poses.rcm1 + t)
        items = tool1_parts + self._tool_items(self.T_camera_world @ poses.T_world_tool2, R @ poses.rcm2 + t)
        keydot = self._keydot_item(self.T_camera_world @ poses.T_world_tool1 @ markers.T_TOOL1_KEYDOT)
        marker_px, tilt = (keydot[1], keydot[2]) if keydot else (None, 180.0)
        if keydot:
            plate = keydot[0]
            if plate.color is None:  # its face is towards the camera: in front of the jaws it is mounted on
                plate.depth = min(item.depth for item in tool1_parts[1:]) - 1e-4 if len(tool1_parts) > 1 else plate.depth
            items.append(plate)
        outlines = ImageOutlines(cam, T_camera_task, self._board_px, marker_px, now, self._view)
        gain = self.config.exposure
        for occ in occluders:
            if occ.layer == "scene":
                color = tuple(min(255, round(v * gain)) for v in occ.color)
                items += [_Item(depth, poly, color) for depth, poly in occ.pieces(outlines)]
        items.sort(key=lambda item: -item.depth)
        tissue = [_Item(np.inf, poly, occ.color) for occ in occluders if occ.layer == "tissue" and (poly := occ.polygon(outlines)) is not None]
        front = [_Item(-np.inf, poly, occ.color) for occ in occluders if occ.layer == "front" and (poly := occ.polygon(outlines)) is not None]
        items = tissue + items + front
        keydot_index = next((i for i, item in enumerate(items) if item.name == "keydot"), None)
        for item in items:
            if item.color is None:
                self._keydot.draw(image, self._lookup, item.T_camera_plane, item.polygon, item.polygon)
                if self.config.blur_sigma > 0:
                    self._blur_region(image, item.polygon)
            else:
                fill(image, item.polygon, item.color)
        board_hidden = hidden_fraction(self._board_px, [item.polygon for item in items], cam.width, cam.height)
        keydot_hidden = 1.0
        if keydot_index is not None:
            keydot_hidden = hidden_fraction(marker_px, [item.polygon for item in items[keydot_index + 1:]], cam.width, cam.height)
        self._add_noise(image, sequence)
        frame = Frame(image=image, timestamp=float(now), sequence=sequence)
        return RenderedFrame(frame, FrameTruth(sequence, float(now), board_hidden, keydot_hidden, tilt))

    def _blur_region(self, image: np.ndarray, polygon: np.ndarray) -> None:
        r = int(np.ceil(3 * self.config.blur_sigma))
        x0, y0 = np.maximum(np.floor(polygon.min(axis=0)).astype(int) - r, 0)
        x1, y1 = np.minimum(np.ceil(polygon.max(axis=0)).astype(int) + r + 1, [image.shape[1], image.shape[0]])
        if x1 > x0 and y1 > y0:
            roi = image[y0:y1, x0:x1]
            cv2.GaussianBlur(roi, (0, 0), self.config.blur_sigma, dst=roi)

    def _add_noise(self, image: np.ndarray, sequence: int) -> None:
        if self.config.noise_sigma <= 0:
            return
        rng = np.random.default_rng([self.config.seed, sequence])
        k, row = int(rng.integers(_NOISE_FIELDS)), int(rng.integers(_NOISE_ROWS + 1))
        h = image.shape[0]
        cv2.add(image, self._noise_up[k, row:row + h], dst=image)
        cv2.subtract(image, self._noise_down[k, row:row + h], dst=image)
