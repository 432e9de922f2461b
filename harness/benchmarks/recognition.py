"""Surgeme recognition's costs (`ciac-harness bench-recognition`): online inference per step
and training throughput.

Online: an `OnlineSurgemeClassifier` is fed one 20 Hz step at a time (after filling
its window), timing each `push` (inference + EMA + threshold), as the controller would
pay it; the eager module's batch-1 forward is timed beside it for the ratio, and the
grammar HMM filter's update alone (the model's grammar, or a uniform one for a model
without), which replaces the EMA under `--post grammar`. Training:
one epoch of `train_model` over synthetic recordings at stride 1, in windows per second.
Wall-clock timing is the point here; nothing in a scenario path reads it.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from controller.recognition.features import N_FEATURES
from controller.recognition.grammar import GrammarFilter, SurgemeGrammar
from controller.recognition.model import SurgemeTransformer
from controller.recognition.online import OnlineSurgemeClassifier
from harness.training.config import TrainConfig
from harness.training.synthetic import synthetic_recordings
from harness.training.trainer import WindowBank, train_model


def _stats(seconds: list[float]) -> dict[str, float]:
    ms = np.asarray(seconds) * 1e3
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)), "samples": len(ms)}


def recognition_figures(model: SurgemeTransformer | None, steps: int, train_recordings: int, threads: int,
                        seed: int) -> dict:
    """Timings of `model` (None: an untrained default one) online, and of one training epoch."""
    torch.manual_seed(seed)
    model = model if model is not None else SurgemeTransformer().eval()
    rng = np.random.default_rng(seed)
    online = OnlineSurgemeClassifier(model)
    period = online.period
    stream = rng.normal(size=(online.window + steps, N_FEATURES))
    for k in range(online.window):
        online.push(k * period, stream[k])
    step_times = []
    for k in range(online.window, len(stream)):
        t0 = time.perf_counter()
        online.push(k * period, stream[k])
        step_times.append(time.perf_counter() - t0)
    eager_times = []
    window = torch.from_numpy(stream[:online.window].astype(np.float32)).unsqueeze(0)
    with torch.inference_mode():
        for _ in range(min(steps, 500)):
            t0 = time.perf_counter()
            model(window)
            eager_times.append(time.perf_counter() - t0)
    grammar_filter = GrammarFilter(model.grammar or SurgemeGrammar.uniform())
    grammar_times = []
    for p in rng.dirichlet(np.ones(5), size=steps):
        t0 = time.perf_counter()
        grammar_filter.update(p)
        grammar_times.append(time.perf_counter() - t0)
    online_stats, eager_stats, grammar_stats = _stats(step_times), _stats(eager_times), _stats(grammar_times)

    recordings = synthetic_recordings(train_recordings, 600, seed)
    windows = len(WindowBank(recordings))
    config = replace(TrainConfig(), epochs=1, stride=1, seed=seed, threads=threads, validation_fraction=0.0)
    t0 = time.perf_counter()
    train_model(recordings, config, strategy=None)
    train_seconds = time.perf_counter() - t0
    return {
        "online_step": online_stats, "eager_forward_batch1": eager_stats, "grammar_filter_update": grammar_stats,
        "eager_over_online": eager_stats["median_ms"] / online_stats["median_ms"],
        "training": {"windows": windows, "seconds": train_seconds, "windows_per_s": windows / train_seconds,
                     "threads": threads, "batch_size": config.batch_size},
    }
