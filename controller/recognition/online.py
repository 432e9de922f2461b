"""Online surgeme recognition at 20 Hz: the Transformer, then a post-processing filter.

The filter (`controller.recognition.filters`: the paper's EMA 10 + threshold 0.8 by
default, or the grammar HMM of the model file) holds the last emitted class; before the
first emission the recogniser is undecided (None).

`OnlineSurgemeClassifier` serves `SurgemeSource`: the controller may call `push` or
`update` on every tick (1 kHz); samples are taken on the model's 20 Hz grid, anchored
at the first sample, and the rest are ignored. A sample with non-finite numbers is
counted and skipped; a silence longer than MAX_GAP_STEPS periods empties the window
(a window across a gap is not 3 s of motion), while the emitted class is held.

`push` is `take_slot` (the 20 Hz grid: the tick's only part), `ingest` (the window),
`classify` (the forward pass) and `deliver` (the filter). The controller calls them
apart: `controller.recognition_worker` runs `ingest` and `classify` in its thread.

Latency: eager `nn.TransformerEncoder` at batch 1 costs about 1.25 ms here, much of it
Python dispatch around the fused encoder-layer kernel. The classifier therefore runs a
frozen TorchScript trace of the same module (the same aten ops, 0.7 ms here), with one
intra-op thread; `tests/test_recognition_online.py` checks it against the eager model.
"""
from __future__ import annotations

import math
import warnings
from collections import Counter

import numpy as np
import torch

from controller.recognition.features import N_FEATURES, DeviceMotion, features_from_devices
from controller.recognition.filters import PostConfig, build_post_filter
from controller.recognition.model import SurgemeTransformer
from controller.surgeme import Surgeme

#: Slack on the sampling grid for float rounding of tick times (s).
_TOLERANCE = 1e-6
#: A gap of more than this many 20 Hz periods without a sample restarts the window.
MAX_GAP_STEPS = 3


class OnlineSurgemeClassifier:
    """Keeps the last `model.window` steps, classifies each new one, post-processes."""

    def __init__(self, model: SurgemeTransformer, post: PostConfig = PostConfig(), *, num_threads: int = 1) -> None:
        # Batch-1 inference is latency-bound: extra intra-op threads only add hand-off cost.
        # (torch's thread count is process-wide.)
        torch.set_num_threads(num_threads)
        self.model = model.eval()
        self._runner = _frozen_trace(model)
        self.post = build_post_filter(post, model.grammar)
        self.period = 1.0 / model.rate_hz
        self.window = model.window
        # Each sample is written twice, W apart, so the last W steps are always one
        # contiguous slice: no copy or roll per step.
        self._buffer = np.zeros((2 * self.window, N_FEATURES), dtype=np.float32)
        self._head = 0
        self._filled = 0
        self._origin: float | None = None
        self._next_due = -math.inf
        self._last_slot: float | None = None  # the tick's side: the grid
        self._last_sample: float | None = None  # the window's side (the worker's, off the tick)
        self.last_probabilities: np.ndarray | None = None
        self.rejects: Counter[str] = Counter()
        self.samples = 0

    def due(self, now: float) -> bool:
        """Whether a sample at `now` would be taken (on or past the next 20 Hz grid point)."""
        if self._last_slot is not None and now < self._last_slot:
            raise ValueError(f"time went backwards: {now} after {self._last_slot}")
        return now >= self._next_due - _TOLERANCE

    def push(self, now: float, features: np.ndarray) -> None:
        """Offer the 28 features of `now`; taken only if a 20 Hz sample is due, and classified
        at once (`take_slot`, `ingest`, `classify`, `deliver`)."""
        if self.take_slot(now):
            window = self.ingest(now, features)
            if window is not None:
                self.deliver(self.classify(window))

    def take_slot(self, now: float) -> bool:
        """Whether a 20 Hz sample is due at `now`; if so it is taken (the grid moves on)."""
        if not self.due(now):
            return False
        self._schedule(now)
        self._last_slot = now
        return True

    def ingest(self, now: float, features: np.ndarray) -> np.ndarray | None:
        """The features of a taken sample enter the window; the window to classify (its own
        copy, W x 28) once it is full, else None. Samples come in time order."""
        x = np.asarray(features, dtype=np.float64)
        if x.shape != (N_FEATURES,):
            raise ValueError(f"features must have shape ({N_FEATURES},), got {x.shape}")
        if not np.isfinite(x).all():
            self.rejects["non_finite"] += 1
            return None
        if self._last_sample is not None and now - self._last_sample > MAX_GAP_STEPS * self.period + _TOLERANCE:
            self.rejects["gap_restart"] += 1
            self._filled = 0
        self._last_sample = now
        slot = self._head
        self._buffer[slot] = x
        self._buffer[slot + self.window] = x
        self._head = (slot + 1) % self.window
        self._filled = min(self._filled + 1, self.window)
        self.samples += 1
        if self._filled < self.window:
            return None
        return self._buffer[self._head:self._head + self.window].copy()

    def classify(self, window: np.ndarray) -> np.ndarray:
        """The class probabilities of one window: the forward pass, safe in a worker thread."""
        with torch.inference_mode():
            return torch.softmax(self._runner(torch.from_numpy(window).unsqueeze(0))[0], dim=0).numpy()

    def deliver(self, probabilities: np.ndarray) -> None:
        """A window's probabilities reach the post-processing filter (and `last_probabilities`)."""
        self.last_probabilities = probabilities
        self.post.update(probabilities)

    def update(self, now: float, master_left: DeviceMotion, master_right: DeviceMotion,
               psm_left: DeviceMotion, psm_right: DeviceMotion) -> None:
        """`push` from live device states; builds the features only when a sample is due."""
        if self.due(now):
            self.push(now, features_from_devices(master_left, master_right, psm_left, psm_right))

    def current(self, now: float) -> Surgeme | None:
        """The held surgeme (SurgemeSource); None until the first confident window."""
        return self.post.emitted

    def _schedule(self, now: float) -> None:
        if self._origin is None:
            self._origin = now
        # the first grid point beyond now + the tolerance `due` allows, both in seconds: a tick
        # up to _TOLERANCE s before a grid point takes that point, and the next tick must not
        # take it again (at wall clock that was 1 to 2 % of samples, each a step 1 ms long)
        k = math.floor((now + _TOLERANCE - self._origin) / self.period) + 1
        self._next_due = self._origin + k * self.period


def _frozen_trace(model: SurgemeTransformer) -> torch.jit.ScriptModule:
    """A batch-1 TorchScript trace of the eval-mode model, frozen and warmed up.

    torch marks `jit.trace` deprecated in favour of `torch.compile`, which would need a
    C++ toolchain and tens of seconds at start-up; the pinned torch keeps TorchScript.
    """
    example = torch.zeros(1, model.window, N_FEATURES)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        runner = torch.jit.freeze(torch.jit.trace(model, example))
    with torch.inference_mode():
        for _ in range(3):  # the profiling executor optimises on the first calls
            runner(example)
    return runner
