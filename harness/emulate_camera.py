"""The endoscope of a wall-clock dry run: its own process, rendering and serving MJPEG.

pybullet is not thread-safe and the PSMs step at 1 kHz, so the stepping thread only takes
a `Snapshot` when a frame is due (the tool poses, both remote centres and the needle's
arc, a few microseconds) and offers it to the camera. The camera is a device of its own,
as in the lab: `CameraProcess` runs it in a child process, where `EndoscopeStream`
renders each snapshot with OpenCV (`FaultyEndoscope` around `EmulatedEndoscope`, the
needle drawn by `NeedleView`), JPEG-encodes it and publishes it on an `MjpegServer` on
127.0.0.1. In a thread of the stepping process the renderer's Python would hold the GIL
for milliseconds at a time, and the 1 kHz step would wait for it (measured: 15-34 % of
physics ticks late with the camera as a thread); in its own process it shares nothing
with the step but a pipe. If the camera is still busy when newer snapshots come, the
newest replaces the waiting ones (counted in `superseded`): a late camera drops frames,
it never queues them.

`occlude("full")` covers the whole view from the next rendered frame on (no marker can be
seen) until `occlude("off")`: the runtime switch that `emulate --scenario` serves at
`/occlusion` on the MJPEG server (in the camera's process), so a test or an experimenter
can hide the markers whenever it wants, beside the scenario's own timed occlusion schedule.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import time
from array import array
from dataclasses import dataclass
from multiprocessing.connection import Connection

import numpy as np

from firmware_io.endoscope import CameraModel
from harness.emulators.endoscope import ScenePoses
from harness.emulators.endoscope_faults import FaultyEndoscope, ImagePolygon
from harness.emulators.mjpeg import MjpegServer
from harness.lockstep.settings import ScenarioBase
from harness.suture.needle_view import NeedleView

#: s the camera process may take to start listening, and to hand back its figures when closed
START_TIMEOUT, CLOSE_TIMEOUT = 60.0, 10.0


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
    """Renders snapshots and publishes them on `server` (in the camera's process)."""

    def __init__(self, endoscope: FaultyEndoscope, server: MjpegServer) -> None:
        self.endoscope, self.server = endoscope, server
        self._arc = NeedleArc()
        self._scene = (NeedleView(self._arc),)
        self._covered = (*self._scene, full_view_cover(endoscope.inner.camera))
        self.occluded = False
        self.superseded = self.published = self.lost = 0
        self.render_s, self.encode_s = array("d"), array("d")
        self._started: float | None = None
        self._last_publish: float | None = None

    def occlude(self, mode: str) -> None:
        """`full`: every frame rendered from now on shows nothing but the cover; `off`: the scene again."""
        if mode not in OCCLUSIONS:
            raise ValueError(f"occlusion: expected one of {list(OCCLUSIONS)}, got {mode!r}")
        self.occluded = mode == "full"

    def scene(self) -> tuple:
        """What the next frame draws over the instruments: the needle, and the cover if occluded."""
        return self._covered if self.occluded else self._scene

    def render(self, snapshot: Snapshot) -> None:
        """Render `snapshot`, and publish it unless a feed fault drops it."""
        self._arc.body = snapshot.needle_body
        start = time.perf_counter()
        rendered = self.endoscope.capture(snapshot.time, snapshot.poses, self.scene())
        rendered_at = time.perf_counter()
        self.render_s.append(rendered_at - start)
        if rendered.frame is None:  # a feed fault dropped it: nothing goes out
            self.lost += 1
            return
        self.server.publish(rendered.frame.image)
        published_at = time.perf_counter()
        self.encode_s.append(published_at - rendered_at)
        self.published += 1
        self._started = published_at if self._started is None else self._started
        self._last_publish = published_at

    def figures(self) -> dict[str, float | int | None]:
        """Frames superseded, lost to feed faults and published; the published rate and the
        per-frame render and encode times (median, p99), ms."""

        def ms(values: array, q: float) -> float | None:
            return float(np.percentile(np.frombuffer(values, dtype=float), q) * 1e3) if len(values) else None

        span = (self._last_publish - self._started) if self._started is not None else 0.0
        return {"superseded": self.superseded, "lost": self.lost, "published": self.published,
                "rate_hz": (self.published - 1) / span if span > 0 else None,
                "render_median_ms": ms(self.render_s, 50), "render_p99_ms": ms(self.render_s, 99),
                "encode_median_ms": ms(self.encode_s, 50), "encode_p99_ms": ms(self.encode_s, 99)}


def _newest(link: Connection, stream: EndoscopeStream) -> Snapshot | None:
    """The next snapshot to render: the newest of those waiting (None: close)."""
    snapshot = link.recv()
    while snapshot is not None and link.poll():
        snapshot = link.recv()
        stream.superseded += 1  # the waiting one is dropped: a newer snapshot or the close came
    return snapshot


def leave_realtime() -> None:
    """Run at the host's ordinary policy even when emulate was started real-time (`chrt -f`).

    The endoscope is no 1 kHz loop: a frame a little late is what a real feed does. At a
    real-time policy its rendering (about a tenth of a core) counted against the kernel's
    real-time budget, 95 % of each second (sched_rt_runtime_us), and a CPU that uses it
    up stalls every real-time thread on it, the PSMs' and the controller's loops too, for
    the rest of that second's period ("RT throttling activated" in the kernel log here)."""
    with contextlib.suppress(AttributeError, OSError):  # not Linux, or not allowed: nothing to leave
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _camera_main(scenario: ScenarioBase, seed: int, port: int, link: Connection) -> None:
    """The camera process: listen, say where, render what comes until told to close, hand back the figures."""
    from harness.lockstep.camera_link import scenario_endoscope

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it closes the camera
    leave_realtime()
    endoscope = scenario_endoscope(scenario, seed)
    streams: list[EndoscopeStream] = []
    try:
        server = MjpegServer(port=port, controls={"occlusion": lambda mode: streams[0].occlude(mode)})
    except OSError as error:
        link.send(error)
        return
    stream = EndoscopeStream(endoscope, server)
    streams.append(stream)
    link.send(server.url)
    try:
        while (snapshot := _newest(link, stream)) is not None:
            stream.render(snapshot)
    except EOFError:  # the stepping process is gone
        return
    finally:
        server.close()
    link.send(stream.figures())


class CameraProcess:
    """The parent's handle on the endoscope's process: start it, offer snapshots, close it."""

    def __init__(self, scenario: ScenarioBase, seed: int, port: int = 0) -> None:
        self._args = (scenario, seed, port)
        self._link: Connection | None = None
        self._process: multiprocessing.process.BaseProcess | None = None
        self.url = ""
        self.offered = 0
        self.link_lost = False
        self._figures: dict[str, float | int | None] = {}

    def start(self) -> None:
        """Spawn the camera and wait until it listens; OSError if it cannot (a port in use)."""
        context = multiprocessing.get_context("spawn")  # nothing of pybullet's or the threads' state
        parent, child = context.Pipe()
        self._process = context.Process(target=_camera_main, args=(*self._args, child), name="endoscope",
                                        daemon=True)
        self._process.start()
        child.close()
        self._link = parent
        if not parent.poll(START_TIMEOUT):
            self.close()
            raise OSError(f"the endoscope's process did not start listening within {START_TIMEOUT:.0f} s")
        answer = parent.recv()
        if isinstance(answer, OSError):
            self.close()
            raise answer
        self.url = answer

    def offer(self, snapshot: Snapshot) -> None:
        """From the stepping thread: the frame due now. A camera process that died is counted, never raised."""
        if self.link_lost or self._link is None:
            return
        try:
            self._link.send(snapshot)
            self.offered += 1
        except OSError:  # BrokenPipeError: the camera died; the controller sees a stale feed
            self.link_lost = True

    def close(self) -> None:
        """Tell the camera to stop, take its figures and wait for it to end; idempotent."""
        link, self._link = self._link, None
        if link is not None:
            try:
                link.send(None)
                if link.poll(CLOSE_TIMEOUT):
                    self._figures = link.recv()
            except (OSError, EOFError):
                self.link_lost = True
            link.close()
        if self._process is not None:
            self._process.join(timeout=CLOSE_TIMEOUT)
            if self._process.is_alive():
                self._process.kill()
                self._process.join()

    def figures(self) -> dict[str, float | int | None]:
        """Snapshots offered and, after `close`, what the camera did with them (`EndoscopeStream.figures`)."""
        empty = dict.fromkeys(("superseded", "lost", "published", "rate_hz", "render_median_ms",
                               "render_p99_ms", "encode_median_ms", "encode_p99_ms"))
        return {"offered": self.offered, "link_lost": self.link_lost, **(self._figures or empty)}
