"""The endoscope of a wall-clock dry run: frames rendered off the 1 kHz thread, served as MJPEG.

pybullet is not thread-safe and the PSMs step at 1 kHz, so the stepping thread only takes
a `Snapshot` when a frame is due (the tool poses, both remote centres and the needle's
arc, a few microseconds) and offers it; `EndoscopeStream` renders it in its own thread
with OpenCV (`FaultyEndoscope` around `EmulatedEndoscope`, the needle drawn by
`NeedleView`), JPEG-encodes it and publishes it on an `MjpegServer` on 127.0.0.1. If the
camera thread is still busy when the next snapshot comes, the newer one replaces the
waiting one (counted in `superseded`): a late camera drops frames, it never queues them.

`occlude("full")` covers the whole view from the next rendered frame on (no marker can be
seen) until `occlude("off")`: the runtime switch that `emulate --scenario` serves at
`/occlusion` on the MJPEG server, so a test or an experimenter can hide the markers
whenever it wants, beside the scenario's own timed occlusion schedule.
"""
from __future__ import annotations

import threading
import time
from array import array
from dataclasses import dataclass

import numpy as np

from firmware_io.endoscope import CameraModel
from harness.emulators.endoscope import ScenePoses
from harness.emulators.endoscope_faults import FaultyEndoscope, ImagePolygon
from harness.emulators.mjpeg import MjpegServer
from harness.suture.needle_view import NeedleView


@dataclass(frozen=True)
class Snapshot:
    """What a frame shows, read on the stepping thread at its capture time."""

    time: float  # on the scenario's clock: its occlusion schedule and feed faults are timed by it
    poses: ScenePoses
    needle_body: np.ndarray  # the needle's sampled arc, task frame (N x 3)


class NeedleArc:
    """The needle as a snapshot holds it: the one method `NeedleView` reads of a `Needle`."""

    def __init__(self) -> None:
        self.body = np.zeros((0, 3))

    def body_task(self) -> np.ndarray:
        return self.body


#: what `EndoscopeStream.occlude` takes: the whole view covered, or nothing added
OCCLUSIONS = ("full", "off")


def full_view_cover(camera: CameraModel) -> ImagePolygon:
    """A polygon in front of everything, a pixel beyond every edge of the image."""
    w, h = camera.width, camera.height
    return ImagePolygon(points=[(-1.0, -1.0), (w + 1.0, -1.0), (w + 1.0, h + 1.0), (-1.0, h + 1.0)])


class EndoscopeStream:
    """Renders offered snapshots in its own thread and publishes them on `server`."""

    def __init__(self, endoscope: FaultyEndoscope, server: MjpegServer) -> None:
        self.endoscope, self.server = endoscope, server
        self._arc = NeedleArc()
        self._scene = (NeedleView(self._arc),)
        self._covered = (*self._scene, full_view_cover(endoscope.inner.camera))
        self.occluded = False
        self._condition = threading.Condition()
        self._pending: Snapshot | None = None
        self._closed = False
        self.offered = self.superseded = self.published = self.lost = 0
        self.render_s, self.encode_s = array("d"), array("d")
        self._started: float | None = None
        self._last_publish: float | None = None
        self._thread = threading.Thread(target=self._run, name="endoscope", daemon=True)

    @property
    def url(self) -> str:
        return self.server.url

    def start(self) -> None:
        self._thread.start()

    def occlude(self, mode: str) -> None:
        """`full`: every frame rendered from now on shows nothing but the cover; `off`: the scene again."""
        if mode not in OCCLUSIONS:
            raise ValueError(f"occlusion: expected one of {list(OCCLUSIONS)}, got {mode!r}")
        self.occluded = mode == "full"

    def scene(self) -> tuple:
        """What the next frame draws over the instruments: the needle, and the cover if occluded."""
        return self._covered if self.occluded else self._scene

    def offer(self, snapshot: Snapshot) -> None:
        """From the stepping thread: the frame due now (replaces one not yet rendered)."""
        with self._condition:
            if self._pending is not None:
                self.superseded += 1
            self._pending = snapshot
            self.offered += 1
            self._condition.notify()

    def _run(self) -> None:
        while True:
            with self._condition:
                self._condition.wait_for(lambda: self._closed or self._pending is not None)
                if self._closed:
                    return
                snapshot, self._pending = self._pending, None
            self._arc.body = snapshot.needle_body
            start = time.perf_counter()
            rendered = self.endoscope.capture(snapshot.time, snapshot.poses, self.scene())
            rendered_at = time.perf_counter()
            self.render_s.append(rendered_at - start)
            if rendered.frame is None:  # a feed fault dropped it: nothing goes out
                self.lost += 1
                continue
            self.server.publish(rendered.frame.image)
            published_at = time.perf_counter()
            self.encode_s.append(published_at - rendered_at)
            self.published += 1
            self._started = published_at if self._started is None else self._started
            self._last_publish = published_at

    def close(self) -> None:
        with self._condition:
            self._closed = True
            self._condition.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.server.close()

    def figures(self) -> dict[str, float | int | None]:
        """Frames offered, superseded, lost to feed faults and published; the published rate
        and the per-frame render and encode times (median, p99), ms."""

        def ms(values: array, q: float) -> float | None:
            return float(np.percentile(np.frombuffer(values, dtype=float), q) * 1e3) if len(values) else None

        span = (self._last_publish - self._started) if self._started is not None else 0.0
        return {"offered": self.offered, "superseded": self.superseded, "lost": self.lost, "published": self.published,
                "rate_hz": (self.published - 1) / span if span > 0 else None,
                "render_median_ms": ms(self.render_s, 50), "render_p99_ms": ms(self.render_s, 99),
                "encode_median_ms": ms(self.encode_s, 50), "encode_p99_ms": ms(self.encode_s, 99)}
