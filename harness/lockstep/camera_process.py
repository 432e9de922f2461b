"""The endoscope's drawing and the marker tracker in a worker process, bit for bit as inline.

A frame captured at t reaches the controller at t + latency (simulated); that latency is
when the frame is drawn and tracked, beside the tick loop. The tick's process plans each
frame (`FaultyEndoscope.plan`: its faults, sequence number and timestamp; microseconds)
and sends the plan with the poses at t and a snapshot of the scene's occluders (the
needle's arc) to the child, which draws it and runs the tracker on it. Only poses go in
and detections come out: the controller gets a stand-in `Frame` (the real timestamp and
sequence, a 1 x 1 image) on its delayed feed, and `CameraWorker.process` stands for
`MarkerTracker.process` in the controller's `VisionWorker` (its thread; the tick waits
for a due result in lock-step, as it does for the inline tracker), answering with the
child's result for that frame. The child's tracker is built like the controller's (same
camera model and limits) and sees the same frames in the same order with the same
staleness verdicts, so its results are the ones the controller's own tracker would give.

Whether a frame is tracked as soon as it is drawn or only once the controller reads it
is decided when it is planned. On a feed without jitter or reordering every delivered frame
is read, in capture order, within a tick of t + latency, so its staleness at reading is
known then (fresh, or stale: a frozen frame's old timestamp) and it is tracked at once.
Otherwise (a jittery feed, an earlier frame still waiting to be read, a staleness too near
its limit to call) the child keeps the drawn frame and tracks it when the controller reads
it, at the reading time. `process` checks that the frames tracked ahead are read as
assumed. When one is not (a fault injected into the controller's feed delays or drops
frames), the child's tracker goes back to its memory before that frame
(`MarkerTracker.restore`), tracks what was really read, and from then on every frame is
tracked when read: the results stay those of the inline tracker.

A daemonic process (a `multiprocessing.Pool` worker) cannot start it: there the camera runs
inline. The study's pool (`harness.jobs.pool`, concurrent.futures) has workers that are not
daemonic, so its C-IAC runs do start one, at nice 5.

With a recording, the tick waits for each drawn frame (its truth and, for the image
channel, its pixels) so that every message is written when it would be inline.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import threading
from array import array
from collections import OrderedDict, deque
from collections.abc import Sequence
from multiprocessing.connection import Connection
from time import perf_counter, process_time
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from controller.vision import MarkerTracker, TrackerLimits, TrackerMemory, VisionResult
from firmware_io.endoscope import CameraModel, Frame
from harness.emulators.endoscope import Occluder, RenderedFrame, SceneOccluder, ScenePoses
from harness.emulators.endoscope_faults import FramePlan

if TYPE_CHECKING:
    from harness.lockstep.settings import ScenarioBase

#: the image of a frame handed to the controller while its pixels stay in the camera process
STAND_IN = np.zeros((1, 1, 3), np.uint8)
STAND_IN.flags.writeable = False
#: how a drawn frame is tracked: at once (fresh or stale at its reading), when read, or never (lost on the link)
FRESH, STALE, WHEN_READ, NEVER = "fresh", "stale", "when read", "never"
#: drawn frames the child keeps for tracking when read or again (0.8 s at 30 Hz; frames in flight are a few)
_KEPT = 24
#: the child's niceness over the tick loop's beside a world stepping inline (or without SCHED_IDLE)
_NICE = 5
#: slack on staleness verdicts made ahead of the reading, s
_MARGIN = 1e-6


def can_start() -> bool:
    """Whether this process may start a worker process: not a daemonic one (a
    `multiprocessing.Pool` worker), where the camera stays inline."""
    return not multiprocessing.current_process().daemon


@runtime_checkable
class Snapshot(Protocol):
    """A scene occluder that draws from live state (the needle) gives a picklable copy of what it draws now."""

    def snapshot(self) -> Occluder | SceneOccluder: ...


def _frozen(occluders: Sequence[Occluder | SceneOccluder]) -> list[Occluder | SceneOccluder]:
    return [occ.snapshot() if isinstance(occ, Snapshot) else occ for occ in occluders]


def _serve(scenario: ScenarioBase, seed: int, camera: CameraModel, limits: TrackerLimits, jobs: Connection,
           drawn: Connection, results: Connection, idle: bool) -> None:
    """The child: draw every plan in order, track as each plan says, time both. Its work has
    the latency's slack, the tick and the world's step thread (`harness.lockstep.rig`) have
    none: it yields to them on a shared core, `idle` (beside a step thread) running only where
    a core would idle (SCHED_IDLE; with nice 5 a step thread woken beside it waited its turn: a
    C-IAC suture ran at 1.4-1.5x, at SCHED_IDLE 1.7-2.0x), else at nice 5 (a world stepping
    inline, as in a job pool's worker: the suture study's C-IAC runs took 13 % longer with
    SCHED_IDLE there)."""
    if idle and hasattr(os, "SCHED_IDLE"):  # Linux: lowering one's own class needs no privilege
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    else:
        os.nice(_NICE)
    from harness.lockstep.camera_link import scenario_endoscope  # the module that imports this one

    endoscope, tracker = scenario_endoscope(scenario, seed), MarkerTracker(camera, limits)
    kept: OrderedDict[int, Frame] = OrderedDict()  # drawn frames that may still be tracked (again)
    memories: OrderedDict[int, TrackerMemory] = OrderedDict()  # the tracker before each frame tracked ahead
    draw_s, track_s = array("d"), array("d")
    epoch = 0
    drawn.send("ready")
    cpu_at_ready = process_time()

    def track(frame: Frame, now: float | None) -> None:
        t0 = perf_counter()
        result = tracker.process(frame, now)
        track_s.append(perf_counter() - t0)
        results.send((epoch, frame.sequence, result))

    def keep(store: OrderedDict, sequence: int, value: object) -> None:
        store[sequence] = value
        while len(store) > _KEPT:
            store.popitem(last=False)

    while True:
        message = jobs.recv()
        if message[0] == "frame":
            _, plan, poses, scene, mode, reply = message
            t0 = perf_counter()
            rendered = endoscope.draw(plan, poses, scene)
            draw_s.append(perf_counter() - t0)
            if reply:
                drawn.send(rendered)
            if rendered.frame is None or mode == NEVER:
                continue
            keep(kept, plan.sequence, rendered.frame)
            if mode != WHEN_READ:
                keep(memories, plan.sequence, tracker.memory())
                track(rendered.frame, None if mode == FRESH else math.inf)
        elif message[0] == "track":
            _, sequence, now = message
            track(kept[sequence], now)
        elif message[0] == "rewind":
            _, back_to, sequence, now = message
            tracker.restore(memories[back_to])
            memories.clear()
            epoch += 1
            track(kept[sequence], now)
        else:  # close
            drawn.send((draw_s, track_s, process_time() - cpu_at_ready))
            return


class CameraWorker:
    """The tick's side of the camera process: `submit` each planned frame, and the controller's
    vision worker calls `process` for each frame it reads (see the module docstring)."""

    def __init__(self, scenario: ScenarioBase, seed: int, tracker: MarkerTracker, period: float,
                 idle: bool = False) -> None:
        """`idle`: the child yields its core outright (SCHED_IDLE; see `_serve`)."""
        latency = scenario.endoscope.latency
        self._ahead = latency.jitter == 0.0 and latency.reorder == 0.0 and scenario.endoscope.camera.rate_hz * period < 0.5
        self.camera, self.limits = tracker.camera, tracker.limits  # what the run's channels read of a tracker
        self._delay, self._period, self._max_age = latency.delay, period, tracker.limits.max_age
        context = multiprocessing.get_context("spawn")
        jobs_out, jobs_in = context.Pipe(duplex=False)  # (receiving end, sending end)
        drawn_out, drawn_in = context.Pipe(duplex=False)
        results_out, results_in = context.Pipe(duplex=False)
        self._process = context.Process(target=_serve, name="ciac-camera", daemon=True, args=(
            scenario, seed, tracker.camera, tracker.limits, jobs_out, drawn_in, results_in, idle))
        self._process.start()
        for end in (jobs_out, drawn_in, results_in):
            end.close()
        self._jobs, self._drawn, self._results = jobs_in, drawn_out, results_out
        self._lock = threading.Lock()  # the tick's thread sends frames, the vision thread asks for tracking
        self._speculated: deque[tuple[int, bool]] = deque()  # (sequence, stale) of frames tracked ahead
        self._when_read: set[int] = set()
        self._epoch = 0  # results of a rewound epoch are not the controller's
        self._ready: dict[int, VisionResult] = {}
        self.rewinds = 0
        self.draw_s = self.track_s = array("d")  # the child's times per frame, once closed
        self.cpu_s = 0.0  # the child's CPU s from its ready signal to its close
        self._closed = False
        if self._drawn.recv() != "ready":  # started (its imports and textures) before the run's clock starts
            raise RuntimeError("camera process: no ready signal")

    def _mode(self, now: float, plan: FramePlan, delivered: bool) -> str:
        if not delivered:
            return NEVER
        if not self._ahead or self._when_read:
            return WHEN_READ
        age = now - plan.timestamp + self._delay  # at the reading, up to a tick (and float rounding) more
        if age + 2 * self._period <= self._max_age - _MARGIN:
            return FRESH
        if age > self._max_age + _MARGIN:
            return STALE
        return WHEN_READ

    def submit(self, now: float, plan: FramePlan, poses: ScenePoses, scene: Sequence[Occluder | SceneOccluder],
               delivered: bool, wait: bool) -> RenderedFrame | None:
        """Send frame `plan` (captured at `now`; `delivered`: the link kept it) to be drawn from
        `poses`; with `wait`, the drawn frame (truth and pixels) once the child has it."""
        scene = _frozen(scene)
        with self._lock:
            mode = self._mode(now, plan, delivered)
            if mode in (FRESH, STALE):
                self._speculated.append((plan.sequence, mode == STALE))
            elif mode == WHEN_READ:
                self._when_read.add(plan.sequence)
                self._when_read.discard(plan.sequence - _KEPT)  # never read (a newer frame overtook it): forgotten
            self._jobs.send(("frame", plan, poses, scene, mode, wait))
        return self._drawn.recv() if wait else None

    def process(self, frame: Frame, now: float | None = None) -> VisionResult:
        """The child's result for `frame`, read by the controller at `now` (`MarkerTracker.process`'s place)."""
        sequence = frame.sequence
        stale = now is not None and now - frame.timestamp > self._max_age
        with self._lock:
            speculated = self._speculated
            if speculated and speculated[0] == (sequence, stale):
                speculated.popleft()
            elif speculated:  # the frame tracked ahead at the head was not read as assumed: go back before it
                self._when_read.update(s for s, _ in speculated)
                self._when_read.discard(sequence)
                back_to = speculated[0][0]
                speculated.clear()
                self._ahead, self._epoch, self.rewinds = False, self._epoch + 1, self.rewinds + 1
                self._ready.clear()
                self._jobs.send(("rewind", back_to, sequence, now))
            elif sequence in self._when_read:
                self._when_read.discard(sequence)
                self._jobs.send(("track", sequence, now))
            else:
                raise RuntimeError(f"camera process: frame {sequence} was never sent to be tracked")
        ready = self._ready
        while sequence not in ready:
            epoch, done, result = self._results.recv()
            if epoch == self._epoch:
                ready[done] = result
        return ready.pop(sequence)

    def close(self) -> None:
        """Stop the child (idempotent); its per-frame times stay in `draw_s` and `track_s`, its
        CPU time in `cpu_s`."""
        if self._closed:
            return
        self._closed = True
        try:
            with self._lock:
                self._jobs.send(("close",))
            self.draw_s, self.track_s, self.cpu_s = self._drawn.recv()  # every drawn frame asked for was taken
        except (EOFError, OSError, BrokenPipeError):
            pass  # the child is gone already
        self._process.join(timeout=5.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join()
        for end in (self._jobs, self._drawn, self._results):
            end.close()
