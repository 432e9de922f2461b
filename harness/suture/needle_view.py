"""The suture needle as the endoscope sees it: a thin steel ribbon among the instruments.

`NeedleView` is a scene occluder of the emulated endoscope (`SceneOccluder`): every frame
it reads the live `Needle` (its sampled arc in the task frame), keeps what lies above the
tissue (task z >= 0; the tissue hides the rest: the arc is cut where it crosses z = 0, at
the interpolated crossing), cuts what is left to the camera's near plane and view pyramid
(projecting points behind the camera, or far outside the view, means nothing), projects
it and offsets the projected polyline by half the wire's image width on both sides. The
width is the wire's diameter at each point's depth through the focal length (lens
distortion neglected), never thinner than `min_width_px` so that a far needle still shows.

A visible run is returned as short pieces of `chunk` segments, each with its own mean
depth, so that the painter's sort in the endoscope puts the part of the arc behind the
keydot plate under it and the part in front over it (the needle sits in the jaw that
carries the plate, and its arc spans more depth than the plate and jaws do). Neighbouring
pieces share a segment, so the ribbon shows no seams. A needle through the tissue gives
two runs (both ends); a needle out of view gives no pieces.
"""
from __future__ import annotations

from itertools import pairwise
from typing import Literal

import numpy as np

from firmware_io.endoscope import CameraModel
from harness.emulators.endoscope import ImageOutlines
from harness.emulators.endoscope_draw import clip_segment, inside_view
from harness.suture.needle import Needle

#: BGR, polished steel under the endoscope's light
STEEL = (200, 198, 192)
#: the needle's wire diameter (m)
WIRE_DIAMETER = 0.0006


def above(points: np.ndarray, values: np.ndarray) -> list[np.ndarray]:
    """The runs of a polyline (N x 3) where `values` (one per point) >= 0, each cut at the
    interpolated crossing of zero; runs of fewer than two points are dropped."""
    inside = values >= 0.0
    if inside.all():
        return [points] if len(points) >= 2 else []
    runs, run = [], []
    for i in range(len(points)):
        if inside[i]:
            run.append(points[i])
        if i + 1 < len(points) and inside[i] != inside[i + 1]:
            t = values[i] / (values[i] - values[i + 1])
            run.append(points[i] + t * (points[i + 1] - points[i]))
            if inside[i]:
                runs.append(run)
                run = []
    if run:
        runs.append(run)
    return [np.array(r) for r in runs if len(r) >= 2]


def in_view(points_camera: np.ndarray, view: tuple[float, float, float]) -> list[np.ndarray]:
    """The runs of a camera-frame polyline inside the near plane and view pyramid `view`
    (near, half-width, half-height, as `clip_segment` takes them)."""
    if inside_view(points_camera, *view):
        return [points_camera]
    runs: list[list[np.ndarray]] = []
    joined = False  # whether the last segment reached its end point unclipped
    for A, B in pairwise(points_camera):
        clipped = clip_segment(A, B, *view)
        if clipped is None:
            joined = False
            continue
        start, end = clipped
        if joined and np.array_equal(start, A):
            runs[-1].append(end)
        else:
            runs.append([start, end])
        joined = np.array_equal(end, B)
    return [np.array(r) for r in runs]


class _Arc:
    """A needle's arc frozen at one instant: what `NeedleView` reads of a `Needle`."""

    def __init__(self, arc: np.ndarray) -> None:
        self._arc = arc

    def body_task(self) -> np.ndarray:
        return self._arc


class NeedleView:
    """The endoscope's view of `needle`; pass it to `EmulatedEndoscope.capture` among the occluders."""

    layer: Literal["scene"] = "scene"

    def __init__(self, needle: Needle, wire_diameter: float = WIRE_DIAMETER, min_width_px: float = 1.5,
                 color: tuple[int, int, int] = STEEL, chunk: int = 4) -> None:
        if not (wire_diameter > 0.0 and min_width_px > 0.0 and chunk >= 1):
            raise ValueError(f"NeedleView needs wire_diameter > 0, min_width_px > 0 and chunk >= 1, got "
                             f"{wire_diameter}, {min_width_px}, {chunk}")
        self.needle, self.color = needle, color
        self.wire_diameter, self.min_width_px, self.chunk = wire_diameter, min_width_px, chunk

    def snapshot(self) -> NeedleView:
        """The view of the needle as it lies now, for a renderer in another process
        (`harness.lockstep.camera_process`)."""
        return NeedleView(_Arc(self.needle.body_task()), self.wire_diameter, self.min_width_px, self.color,
                          self.chunk)

    def pieces(self, outlines: ImageOutlines) -> list[tuple[float, np.ndarray]]:
        """(camera-frame depth, pixel polygon) of every visible piece of the arc; [] when none shows."""
        arc = self.needle.body_task()
        pieces: list[tuple[float, np.ndarray]] = []
        for run in above(arc, arc[:, 2]):
            for visible in in_view(outlines.to_camera(run), outlines.view):
                pieces += self._ribbon(visible, outlines.camera)
        return pieces

    def _ribbon(self, P: np.ndarray, camera: CameraModel) -> list[tuple[float, np.ndarray]]:
        """A run (camera frame, all in view) as ribbon pieces of `chunk` segments."""
        px = camera.project(P)
        focal = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
        half = 0.5 * np.maximum(focal * self.wire_diameter / P[:, 2], self.min_width_px)
        tangent = np.empty_like(px)  # central differences, one-sided at the ends
        tangent[1:-1] = px[2:] - px[:-2]
        tangent[0], tangent[-1] = px[1] - px[0], px[-1] - px[-2]
        offset = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        offset *= (half / np.maximum(np.sqrt((tangent * tangent).sum(axis=1)), 1e-12))[:, None]
        left, right = px + offset, px - offset
        depth = np.concatenate([[0.0], np.cumsum(P[:, 2])]).tolist()  # means of ranges as differences
        last = len(P) - 1
        pieces = []
        for s in range(0, last, self.chunk):
            e = min(s + self.chunk + 1, last) + 1  # one segment shared with the next piece
            pieces.append(((depth[e] - depth[s]) / (e - s), np.concatenate([left[s:e], right[e - 1:s - 1 if s else None:-1]])))
        return pieces
