"""Marker tracking off the tick: the newest frame goes to a worker, its result to a later tick.

`VisionWorker.submit(frame, now)` hands a frame that reached the controller at `now` to
`MarkerTracker.process` in a worker thread (`controller.workers`); `results(now)` gives
the `VisionResult`s that count at `now`. Deterministic (lock-step): every frame is
tracked, in order, and its result counts at `now + latency`. Wall clock: only the newest
frame waits for the thread; a frame still queued when a newer one comes is dropped.
The counters are what the dry run reports.
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field

from controller.vision import MarkerTracker, VisionResult
from controller.workers import Processing, Worker
from firmware_io.endoscope import Frame


@dataclass
class VisionCounters:
    """Frames received from the source, tracked (their results reached the tick), dropped
    unprocessed, and each result's capture-to-tick latency, s (8 bytes a frame: 0.9 MB an hour at 30 Hz)."""

    received: int = 0
    processed: int = 0
    dropped: int = 0
    latency: array = field(default_factory=lambda: array("d"))


class VisionWorker:
    """The tracker behind a `Worker`; one per camera feed."""

    def __init__(self, tracker: MarkerTracker, processing: Processing) -> None:
        self.tracker = tracker
        self.processing = processing
        self.counters = VisionCounters()
        self._worker: Worker[tuple[Frame, float], VisionResult] = Worker(self._track, "vision", processing)

    def _track(self, job: tuple[Frame, float]) -> VisionResult:
        frame, arrival = job
        return self.tracker.process(frame, arrival)

    def submit(self, frame: Frame, now: float) -> None:
        """A frame that reached the controller at `now` (its staleness is judged at `now`)."""
        counters = self.counters
        counters.received += 1
        if not self.processing.deterministic:
            counters.dropped += self._worker.drop_queued()
        self._worker.submit((frame, now), now)

    def results(self, now: float) -> list[VisionResult] | tuple[()]:
        """The results that count at `now`, oldest first (usually none: no allocation then)."""
        if not self._worker.pending:
            return ()
        out = [result for _, result in self._worker.take(now)]
        counters = self.counters
        counters.processed += len(out)
        counters.latency.extend(now - result.timestamp for result in out)
        return out

    def dispatch(self) -> None:
        """Start the frame submitted this tick (controller.workers: the tick's last step)."""
        self._worker.dispatch()

    @property
    def durations(self) -> array:
        """s of tracking each frame (the worker's time, beside the tick)."""
        return self._worker.durations

    def close(self) -> None:
        self._worker.close()
