"""The recogniser off the tick: the tick takes the 20 Hz sample, a worker does the rest.

At each 20 Hz sample the tick only takes the grid slot and hands over what the devices
report: both masters' newest states and both PSMs' measured joints (no arrays built).
The worker (`controller.workers`) turns them into the recogniser's input, in sample
order: each tool's pose by forward kinematics and its velocities (`ToolMotion`), the 28
features, the window (`OnlineSurgemeClassifier.ingest`), and the Transformer's forward
pass on a full window. The probabilities reach the post-processing filter on the tick
where they count (`poll`).

Deterministic (lock-step): every sample is its own job, counted at its sample time plus
the declared latency, so a run is the same bit for bit as inline. Wall clock: a sample
that comes while the worker is still busy waits on the tick's side and goes with the
next one; the worker takes every waiting sample into the window (the next step sees the
whole motion) and classifies only the newest, and each older full window is a missed
step.
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass

import numpy as np

from controller import kinematics
from controller.recognition.features import DeviceMotion, features_from_devices
from controller.recognition.online import OnlineSurgemeClassifier
from controller.tool_motion import ToolMotion
from controller.workers import Processing, Worker

#: one 20 Hz sample as the tick hands it over: time, the masters (left, right) and the
#: PSMs' measured joints (left, right: six joints then the jaw)
DeviceSample = tuple[float, DeviceMotion, DeviceMotion, tuple[float, ...], tuple[float, ...]]


@dataclass
class RecognitionCounters:
    """Full windows (steps), and those not classified because the worker was busy."""

    steps: int = 0
    missed: int = 0


class RecognitionWorker:
    """An `OnlineSurgemeClassifier` fed from raw device samples by a `Worker`."""

    def __init__(self, recogniser: OnlineSurgemeClassifier, processing: Processing) -> None:
        self.recogniser = recogniser
        self.processing = processing
        self.counters = RecognitionCounters()
        #: the tools' motion (left, right), kept by the worker between samples
        self.tool_motion = (ToolMotion(), ToolMotion())
        self._waiting: list[DeviceSample] = []
        self._worker: Worker[list[DeviceSample], np.ndarray | None] = Worker(self._classify_newest, "recognition",
                                                                              processing)

    def sample(self, now: float, master_left: DeviceMotion, master_right: DeviceMotion,
               joints_left: tuple[float, ...], joints_right: tuple[float, ...]) -> None:
        """The devices at `now` if a 20 Hz sample is due; handed to the worker (the tick's part)."""
        if not self.recogniser.take_slot(now):
            return
        self._waiting.append((now, master_left, master_right, joints_left, joints_right))
        if not self.processing.deterministic and self._worker.busy():
            return
        samples, self._waiting = self._waiting, []
        self._worker.submit(samples, now)

    def poll(self, now: float) -> None:
        """Deliver the probabilities that count at `now` to the recogniser's filter."""
        if self._worker.pending:
            for _, probabilities in self._worker.take(now):
                if probabilities is not None:
                    self.recogniser.deliver(probabilities)

    def dispatch(self) -> None:
        """Start the sample submitted this tick (controller.workers: the tick's last step)."""
        self._worker.dispatch()

    def _classify_newest(self, samples: list[DeviceSample]) -> np.ndarray | None:
        """The worker's job: every sample into the window; the newest full window classified."""
        window = None
        for now, master_left, master_right, joints_left, joints_right in samples:
            if window is not None:
                self.counters.missed += 1
            psm_left, psm_right = (motion.sample(now, kinematics.forward(np.array(q[:6])), q[6])
                                   for motion, q in zip(self.tool_motion, (joints_left, joints_right)))
            features = features_from_devices(master_left, master_right, psm_left, psm_right)
            window = self.recogniser.ingest(now, features)
            if window is not None:
                self.counters.steps += 1
        return None if window is None else self.recogniser.classify(window)

    @property
    def durations(self) -> array:
        """s of each job (the worker's time, beside the tick)."""
        return self._worker.durations

    def close(self) -> None:
        self._worker.close()
