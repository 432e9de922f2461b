"""Metrics of a suture run, on the ground truth: surgeme and throw times, the needle plane's
perpendicularity error in Push (the paper's clinical metric), online classification
accuracy and lambda statistics.

Perpendicularity: the CHENA holds the needle plane perpendicular to the jaw, so the
plane's normal is the jaw axis z of the tool frame; the needle plane is perpendicular to
the wound when that normal lies along the wound (task x). The error is the angle between
the normal's line and the wound axis, in [0, 90] degrees (`controller.paradigms
.needle_plane_error`, the quantity C-IAC aligns), sampled while the ground truth is Push.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controller.paradigms import needle_plane_error
from controller.surgeme import Surgeme

JAW_AXIS = np.array([0.0, 0.0, 1.0])


def perpendicularity_deg(R_task_tool: np.ndarray, normal_tool: np.ndarray = JAW_AXIS) -> float:
    """The needle plane's angle off perpendicular to the wound, degrees."""
    return math.degrees(needle_plane_error(np.asarray(R_task_tool, dtype=float), normal_tool))


def stats(values: Sequence[float], keys: tuple[str, ...] = ("mean", "std", "max")) -> dict[str, float | None]:
    """mean/std/min/max of `values` as floats (None for each when there are none)."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return {k: None for k in keys}
    funcs = {"mean": np.mean, "std": np.std, "min": np.min, "max": np.max}
    return {k: float(funcs[k](data)) for k in keys}


def surgeme_times(transitions: Sequence[tuple[float, int, Surgeme]], end: float) -> dict[str, float]:
    """Total time (s) spent in each surgeme, from the ground-truth transitions (time, throw, surgeme)."""
    totals = {s.label: 0.0 for s in Surgeme}
    for (t, _, surgeme), following in zip(transitions, [*transitions[1:], (end, None, None)]):
        totals[Surgeme(surgeme).label] += following[0] - t
    return totals


def throw_times(transitions: Sequence[tuple[float, int, Surgeme]], end: float, completed: int) -> list[float]:
    """Duration (s) of each completed throw: from its first gesture to the next throw's (or the end)."""
    starts: dict[int, float] = {}
    for t, throw, _ in transitions:
        starts.setdefault(throw, t)
    times = []
    for j in range(1, completed + 1):
        finish = starts.get(j + 1, end)
        times.append(finish - starts[j])
    return times


def online_accuracy(truth: np.ndarray, predicted: np.ndarray) -> float | None:
    """Fraction of 20 Hz steps whose prediction equals the ground truth (undecided, -1, counts as wrong)."""
    truth, predicted = np.asarray(truth), np.asarray(predicted)
    if truth.size == 0:
        return None
    return float(np.mean(truth == predicted))
