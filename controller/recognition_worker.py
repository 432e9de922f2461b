"""The recogniser's forward pass off the tick: the tick samples, a worker classifies.

At each 20 Hz sample the tick builds the features and the window
(`OnlineSurgemeClassifier.sample`, microseconds); the Transformer runs in a worker
(`controller.workers`) and its probabilities reach the post-processing filter on the
tick where they count (`deliver`). Deterministic (lock-step): every window is classified
and counts at its sample time plus the declared latency. Wall clock: a window that comes
while the worker is still busy with the last one is not classified (a missed step; the
window itself is kept, so the next step sees the whole motion).
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass

import numpy as np

from controller.recognition.features import DeviceMotion, features_from_devices
from controller.recognition.online import OnlineSurgemeClassifier
from controller.workers import Processing, Worker


@dataclass
class RecognitionCounters:
    """Windows handed to the worker (steps), and those not classified because it was busy."""

    steps: int = 0
    missed: int = 0


class RecognitionWorker:
    """An `OnlineSurgemeClassifier` whose forward pass runs behind a `Worker`."""

    def __init__(self, recogniser: OnlineSurgemeClassifier, processing: Processing) -> None:
        self.recogniser = recogniser
        self.processing = processing
        self.counters = RecognitionCounters()
        self._worker: Worker[np.ndarray, np.ndarray] = Worker(recogniser.classify, "recognition", processing)

    def sample(self, now: float, master_left: DeviceMotion, master_right: DeviceMotion,
               psm_left: DeviceMotion, psm_right: DeviceMotion) -> None:
        """The devices at `now` (a due 20 Hz sample); the window of their features goes to the worker."""
        features = features_from_devices(master_left, master_right, psm_left, psm_right)
        window = self.recogniser.sample(now, features)
        if window is None:
            return
        counters = self.counters
        counters.steps += 1
        if not self.processing.deterministic and self._worker.busy():
            counters.missed += 1
            return
        self._worker.submit(window, now)

    def poll(self, now: float) -> None:
        """Deliver the probabilities that count at `now` to the recogniser's filter."""
        if self._worker.pending:
            for _, probabilities in self._worker.take(now):
                self.recogniser.deliver(probabilities)

    @property
    def durations(self) -> array:
        """s of each forward pass (the worker's time, beside the tick)."""
        return self._worker.durations

    def close(self) -> None:
        self._worker.close()
