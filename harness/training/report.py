"""Figures and tables of an evaluation: row-normalised confusion matrices (PNG) and a rich table.

The PNG shows raw and post-processed matrices side by side; the post-processed one has
an extra "undecided" column, so each row still sums to 100 % of that class's steps.
"""
from __future__ import annotations

import os
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.recognition.model import CLASSES  # noqa: E402
from harness.atomic import save_png  # noqa: E402


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.2f} %"


def confusion_png(summary: dict[str, Any], path: str | os.PathLike[str], title: str) -> None:
    """Write both row-normalised confusion matrices of a `summarise` result."""
    figure, axes = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
    panels = (("raw", summary["confusion_raw"], list(CLASSES)),
              ("EMA + threshold", summary["confusion_post"], [*CLASSES, "undecided"]))
    key = {"raw": "accuracy_raw", "EMA + threshold": "accuracy_post"}
    for ax, (name, counts, columns) in zip(axes, panels):
        counts = np.asarray(counts, dtype=np.float64)
        totals = counts.sum(axis=1, keepdims=True)
        share = np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)
        ax.imshow(share, vmin=0.0, vmax=1.0, cmap="Blues")
        for (i, j), value in np.ndenumerate(share):
            ax.text(j, i, f"{100 * value:.1f}", ha="center", va="center",
                    color="white" if value > 0.5 else "black", fontsize=9)
        ax.set_xticks(range(len(columns)), columns, rotation=30, ha="right")
        ax.set_yticks(range(len(CLASSES)), CLASSES)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(f"{name}: accuracy {_pct(summary[key[name]])}")
    figure.suptitle(f"{title} ({summary['windows']} steps, rows in %)")
    save_png(figure, path, dpi=120)


def results_table(title: str, rows: list[tuple[str, dict[str, Any]]]) -> Table:
    """One row per (label, summary): steps, raw and post-processed accuracy, undecided share."""
    table = Table(title=title)
    for column in ("held out", "steps", "raw", "EMA + threshold", "undecided"):
        table.add_column(column, justify="left" if column == "held out" else "right")
    for label, s in rows:
        table.add_row(label, str(s["windows"]), _pct(s["accuracy_raw"]), _pct(s["accuracy_post"]),
                      _pct(s["undecided"]))
    return table
