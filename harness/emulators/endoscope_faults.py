"""What goes wrong between the phantom and the controller's eyes, as a wrapper.

`FaultyEndoscope` wraps an `EmulatedEndoscope` and is used like it (`due`, `capture`,
`read`). From an `EndoscopeFaults` model (a scenario's `endoscope.faults` block, or
random with a seed) it adds, per frame:

- occluders drawn into the image: an image-space polygon; a cover over a fraction of the
  board (a tissue flap, lying on the phantom under the instruments) or of the keydot
  (in front of it); another instrument crossing the view;
- feed faults: dropped frames (the frame never arrives; its sequence number is spent),
  frozen frames (the last image again with its old, stale timestamp), and bursts of
  either (a time window, or random bursts of `burst_frames`).

Each frame is first planned (`plan`: its faults, sequence number and timestamp, decided
without drawing) and then drawn (`draw`); `capture` does both. The lock-step camera plans
on the tick and draws in a worker process (`harness.lockstep.camera_process`).

Every frame's `FrameTruth` records what was hidden (measured on the drawn polygons by
the renderer) and which faults were active; `log` keeps them all for the recording.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Literal, Union

import cv2
import numpy as np
from pydantic import ConfigDict, Field, field_validator

from controller import markers
from firmware_io.endoscope import Frame, NewestFrame
from harness.emulators.endoscope import (
    EmulatedEndoscope, FrameTruth, ImageOutlines, Occluder, RenderedFrame, SceneOccluder, ScenePoses,
)
from harness.schema import FileModel

_TISSUE, _GLOVE = (120, 135, 200), (110, 110, 115)
_Level = Annotated[int, Field(ge=0, le=255)]
_Colour = tuple[_Level, _Level, _Level]  # BGR


class _Timed(FileModel):
    model_config = ConfigDict(frozen=True)

    start: float = Field(0.0, ge=0.0, description="s, simulated")
    end: float = Field(float("inf"), allow_inf_nan=True, description="s, simulated (exclusive); .inf: never")

    @field_validator("end")
    @classmethod
    def _end_not_nan(cls, end: float) -> float:
        if np.isnan(end):
            raise ValueError("Input should be a number or .inf, not NaN")
        return end

    def active(self, now: float) -> bool:
        return self.start <= now < self.end


class ImagePolygon(_Timed):
    """A polygon fixed in the image (output pixels), e.g. smoke or a blood spot on the lens."""

    kind: Literal["polygon"] = "polygon"
    points: list[tuple[float, float]] = Field(..., min_length=3)
    layer: Literal["tissue", "front"] = "front"
    color: _Colour = _TISSUE

    def polygon(self, outlines: ImageOutlines) -> np.ndarray | None:
        return np.asarray(self.points, dtype=np.float64)


class CoverTarget(_Timed):
    """Covers `fraction` of the board's or the keydot's image area, from one side. On the
    board it is a tissue flap lying on the phantom (under the instruments), from the
    board's task-x = 0 edge; on the keydot it is in front of everything."""

    kind: Literal["cover"] = "cover"
    target: Literal["board", "keydot"] = "board"
    fraction: float = Field(0.5, ge=0.0, le=1.0)
    color: _Colour = _TISSUE

    @property
    def layer(self) -> Literal["tissue", "front"]:
        return "tissue" if self.target == "board" else "front"

    def polygon(self, outlines: ImageOutlines) -> np.ndarray | None:
        if self.fraction <= 0.0:
            return None
        if self.target == "board":
            w, h = markers.BOARD_SIZE
            x, m = _board_cut(outlines, self.fraction), 0.0 if self.fraction < 1.0 else 0.002
            y0, y1 = -0.002, h + 0.002
            t = np.linspace(0.0, 1.0, 8)[:, None]
            near, far = np.column_stack([0 * t - 0.002, y0 + t * (y1 - y0), 0 * t]), np.column_stack([x + m + 0 * t, y1 - t * (y1 - y0), 0 * t])
            return outlines.project_task(np.concatenate([near, far]))
        if outlines.keydot is None:
            return None
        tl, tr, br, bl = outlines.keydot
        grow = 1.5 / max(np.linalg.norm(tr - tl), 1.0)  # 1.5 px beyond the covered edges
        a, b = -grow, self.fraction + (grow if self.fraction >= 1.0 else 0.0)
        top, bottom = tl + (tr - tl) * np.array([[a], [b]]), bl + (br - bl) * np.array([[a], [b]])
        up, down = (tl - bl) * grow, (bl - tl) * grow
        return np.array([top[0] + up, top[1] + up, bottom[1] + down, bottom[0] + down])


def _board_cut(outlines: ImageOutlines, fraction: float) -> float:
    """Task x (m) up to which the board must be covered to hide `fraction` of its image area
    (seen obliquely, its near part is larger in the image than its far part): bisection."""
    w, h = markers.BOARD_SIZE

    def area(x: float) -> float:
        return abs(cv2.contourArea(outlines.project_task(np.array([[0, 0, 0], [x, 0, 0], [x, h, 0], [0, h, 0]], float)).astype(np.float32)))

    total, lo, hi = area(w), 0.0, w
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if area(mid) < fraction * total else (lo, mid)
    return 0.5 * (lo + hi)


class CrossingInstrument(_Timed):
    """Another instrument (or a glove) sweeping across the view between `start` and `end`:
    a bar `width` px wide along direction `angle_deg`, its centre moving from `origin` to
    `destination` (output pixels)."""

    kind: Literal["instrument"] = "instrument"
    origin: tuple[float, float] = (-60.0, 240.0)
    destination: tuple[float, float] = (700.0, 240.0)
    angle_deg: float = 80.0
    width: float = Field(40.0, gt=0.0, description="px")
    end: float = 2.0
    layer: Literal["front"] = "front"
    color: _Colour = _GLOVE

    def polygon(self, outlines: ImageOutlines) -> np.ndarray | None:
        span = self.end - self.start
        s = 0.0 if not np.isfinite(span) or span <= 0 else (outlines.now - self.start) / span
        c = np.asarray(self.origin) + s * (np.asarray(self.destination) - np.asarray(self.origin))
        a = np.radians(self.angle_deg)
        d, n = np.array([np.cos(a), np.sin(a)]) * 2000.0, np.array([-np.sin(a), np.cos(a)]) * self.width / 2
        return np.array([c - d - n, c + d - n, c + d + n, c - d + n])


AnyOccluder = Annotated[Union[ImagePolygon, CoverTarget, CrossingInstrument], Field(discriminator="kind")]


class FeedFault(_Timed):
    """Frames dropped or frozen throughout a time window (a burst)."""

    kind: Literal["drop", "freeze"]


class RandomFeedFaults(FileModel):
    """Per-frame chances, drawn from a generator seeded with (seed, sequence)."""

    model_config = ConfigDict(frozen=True)

    drop_frames: float = Field(0.0, ge=0.0, le=1.0, description="chance a frame is dropped")
    freeze_frames: float = Field(0.0, ge=0.0, le=1.0, description="chance a frame repeats the last one")
    burst: float = Field(0.0, ge=0.0, le=1.0, description="chance a burst of faults starts at a frame")
    burst_frames: int = Field(10, ge=1)
    burst_kind: Literal["drop", "freeze"] = "drop"
    occlude: float = Field(0.0, ge=0.0, le=1.0, description="chance a random cover starts at a frame")
    occlusion_frames: int = Field(30, ge=1)


class EndoscopeFaults(FileModel):
    model_config = ConfigDict(frozen=True)

    occluders: list[AnyOccluder] = []
    feed: list[FeedFault] = []
    random: RandomFeedFaults | None = None
    seed: int = Field(0, ge=0)


@dataclass(frozen=True)
class FramePlan:
    """The feed's decision on one frame, made before anything is drawn: its sequence number,
    its timestamp (a frozen frame keeps the last drawn one's), drawn, frozen or dropped, and
    the fault occluders in it. Small and picklable, so the tick's process plans while another
    draws (`harness.lockstep.camera_process`)."""

    now: float  # capture time, s
    sequence: int
    feed: Literal["draw", "freeze", "drop"]
    timestamp: float  # of the frame the controller would get
    occluders: tuple[Occluder, ...] = ()
    lost: FrameTruth | None = None  # a dropped frame's truth

    @property
    def delivers(self) -> bool:
        return self.feed != "drop"


class FaultyEndoscope:
    """An `EmulatedEndoscope` with occlusions and feed faults; also a `FrameSource`."""

    def __init__(self, inner: EmulatedEndoscope, faults: EndoscopeFaults | None = None) -> None:
        self.inner, self.faults = inner, faults or EndoscopeFaults()
        self.log: list[FrameTruth] = []
        self._last: RenderedFrame | None = None  # the last frame drawn, for freezes
        self._drawn_at: float | None = None  # its capture time (known when planned)
        self._burst_left = 0
        self._random_cover: tuple[int, CoverTarget] | None = None  # (frames left, cover)
        self._newest = NewestFrame()

    def due(self, now: float) -> bool:
        return self.inner.due(now)

    def _random_faults(self, sequence: int) -> tuple[str | None, list[CoverTarget]]:
        spec = self.faults.random
        if spec is None:
            return None, []
        rng = np.random.default_rng([self.faults.seed, sequence])
        draws = rng.random(4)
        feed: str | None = None
        if self._burst_left > 0:
            self._burst_left -= 1
            feed = spec.burst_kind
        elif draws[0] < spec.burst:
            self._burst_left = spec.burst_frames - 1
            feed = spec.burst_kind
        elif draws[1] < spec.drop_frames:
            feed = "drop"
        elif draws[2] < spec.freeze_frames:
            feed = "freeze"
        if self._random_cover is None and draws[3] < spec.occlude:
            cover = CoverTarget(target="board" if rng.random() < 0.5 else "keydot", fraction=float(rng.uniform(0.1, 1.0)))
            self._random_cover = (spec.occlusion_frames, cover)
        covers: list[CoverTarget] = []
        if self._random_cover is not None:
            left, cover = self._random_cover
            covers.append(cover)
            self._random_cover = (left - 1, cover) if left > 1 else None
        return feed, covers

    def plan(self, now: float) -> FramePlan:
        """Decide the faults of the frame due at `now`, spend its sequence number and move the
        schedule on; nothing is drawn (`draw` does that, here or in another process)."""
        sequence = self.inner.sequence
        feed, random_covers = self._random_faults(sequence)
        feed = next((f.kind for f in self.faults.feed if f.active(now)), feed)
        occluders = tuple(o for o in self.faults.occluders if o.active(now)) + tuple(random_covers)
        skipped = self.inner.skip(now)
        if feed == "freeze" and self._drawn_at is not None:
            return FramePlan(float(now), sequence, "freeze", self._drawn_at, occluders)
        if feed == "drop":
            names = tuple(f"occluder:{o.kind}" for o in occluders)
            return FramePlan(float(now), sequence, "drop", float(now), occluders,
                             replace(skipped.truth, dropped=True, faults=names + ("drop",)))
        self._drawn_at = float(now)
        return FramePlan(float(now), sequence, "draw", float(now), occluders)

    def draw(self, plan: FramePlan, poses: ScenePoses, scene: Sequence[Occluder | SceneOccluder] = ()) -> RenderedFrame:
        """The frame `plan` describes (plans drawn in the order they were made): rendered from
        `poses` with `scene`'s occluders (the needle) after the plan's, the last one again, or none."""
        if plan.feed == "freeze":
            last = self._last
            frame = Frame(image=last.frame.image, timestamp=last.frame.timestamp, sequence=plan.sequence)
            truth = replace(last.truth, sequence=plan.sequence, timestamp=plan.now, frozen=True, faults=("freeze",))
            rendered = RenderedFrame(frame, truth)
        elif plan.feed == "drop":
            rendered = RenderedFrame(None, plan.lost)
        else:
            drawn = self.inner.draw(plan.now, poses, [*plan.occluders, *scene], plan.sequence)
            rendered = RenderedFrame(drawn.frame, replace(drawn.truth, faults=tuple(f"occluder:{o.kind}" for o in plan.occluders)))
            self._last = rendered
        self.log.append(rendered.truth)
        if rendered.frame is not None:
            self._newest.offer(rendered.frame)
        return rendered

    def capture(self, now: float, poses: ScenePoses, scene: Sequence[Occluder | SceneOccluder] = ()) -> RenderedFrame:
        """The frame due at `now`, after the faults active at `now`; `scene` holds the scene's own
        occluders (the needle), drawn in every rendered frame but not faults."""
        return self.draw(self.plan(now), poses, scene)

    def read(self) -> Frame | None:
        return self._newest.take()
