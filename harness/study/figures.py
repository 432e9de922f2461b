"""The study report's figures: surgeme and lambda over time (the paper's Fig. 5(d, e)),
tool-tip trajectories, per-surgeme time bars (Table III), per-entry-point bars (Table II).

Every figure is written with `harness.atomic.save_png`, so a report folder
never holds a half-written PNG.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.surgeme import Surgeme  # noqa: E402
from harness.atomic import save_png  # noqa: E402
from harness.study.paper import TABLE_II, TABLE_III  # noqa: E402
from harness.study.statistics import CONTROLLERS, SURGEME_ROWS  # noqa: E402

_COLOURS = {"traditional": "tab:grey", "ciac": "tab:blue"}
_NAMES = {"traditional": "Traditional", "ciac": "C-IAC"}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    return save_png(fig, path)


def timeline_figure(run: dict[str, Any], path: Path) -> Path:
    """Ground truth and recognised surgeme over time, and C-IAC's lambda, for one run."""
    tl = run["timeline"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 5), sharex=True, height_ratios=(3, 2))
    predicted = np.where(tl["predicted"] < 0, np.nan, tl["predicted"]).astype(float)
    top.step(tl["time"], tl["truth"], where="post", color="black", lw=1.4, label="ground truth")
    top.step(tl["time"], predicted, where="post", color="tab:red", lw=0.9, alpha=0.8,
             label="recognised (EMA + threshold)")
    top.set_yticks([int(s) for s in Surgeme], [s.label for s in Surgeme])
    top.set_ylim(-0.5, len(Surgeme) - 0.5)
    accuracy = run.get("online_accuracy")
    title = f"{run['participant']} ({run['skill']}), {_NAMES[run['controller']]}: surgeme over time"
    top.set_title(title + ("" if accuracy is None else f", online accuracy {100 * accuracy:.1f} %"))
    top.legend(loc="upper right", fontsize=8)
    lam = tl["lambda"] if tl["lambda"].ndim > 1 else tl["lambda"][:, None]
    labels = ["lambda"] if lam.shape[1] == 1 else [f"lambda {a}" for a in "xyzrpy"[:lam.shape[1]]]
    for i, label in enumerate(labels):
        bottom.plot(tl["time"], lam[:, i], lw=0.9, label=label)
    bottom.set(xlabel="time (s)", ylabel="lambda", ylim=(-0.05, 1.05))
    bottom.legend(loc="upper right", fontsize=7, ncol=min(len(labels), 6))
    return _save(fig, path)


def trajectories_figure(runs: list[dict[str, Any]], path: Path) -> Path:
    """Top view of both tool tips for every participant, one panel per controller."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    names = sorted({r["participant"] for r in runs})
    colours = plt.cm.tab10(np.linspace(0, 1, max(len(names), 1)))
    for ax, controller in zip(axes, CONTROLLERS):
        for r in (r for r in runs if r["controller"] == controller):
            colour = colours[names.index(r["participant"])]
            for arm, tip in r["tips"].items():
                style = "-" if "right" in arm else ":"
                ax.plot(tip[:, 0] * 1e3, tip[:, 1] * 1e3, style, color=colour, lw=0.6,
                        label=r["participant"] if "right" in arm else None)
        ax.set(title=f"{_NAMES[controller]}: tool tips (solid PSM1, dotted PSM2)", xlabel="x in the PSM base (mm)",
               ylabel="y in the PSM base (mm)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=7, ncol=2)
    return _save(fig, path)


def surgeme_bars_figure(summary: dict[str, Any], path: Path) -> Path:
    """Per-throw time in each surgeme, per skill and controller, with the paper's as markers."""
    skills = list(summary["groups"])
    fig, axes = plt.subplots(1, len(skills), figsize=(4.5 * len(skills), 4), squeeze=False)
    x = np.arange(len(SURGEME_ROWS))
    for ax, skill in zip(axes[0], skills):
        for k, controller in enumerate(CONTROLLERS):
            group = summary["groups"][skill][controller]
            means = [group[row]["mean"] or 0.0 for row in SURGEME_ROWS]
            stds = [group[row]["std"] or 0.0 for row in SURGEME_ROWS]
            ax.bar(x + (k - 0.5) * 0.38, means, 0.38, yerr=stds, color=_COLOURS[controller],
                   label=f"{_NAMES[controller]} (harness)", capsize=3)
            paper = [TABLE_III[row][skill][controller][0] for row in SURGEME_ROWS]
            ax.scatter(x + (k - 0.5) * 0.38, paper, marker="x", color="tab:red", zorder=3,
                       label="paper" if k == 0 else None)
        ax.set_xticks(x, list(SURGEME_ROWS.values()))
        ax.set(title=f"{skill.capitalize()}: time per throw", ylabel="s")
        ax.legend(fontsize=7)
    return _save(fig, path)


def reaching_bars_figure(summary: dict[str, Any], path: Path) -> Path:
    """Reach + insert time per entry point and controller, with the paper's as markers."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, controller in enumerate(CONTROLLERS):
        row = summary["controllers"][controller]
        x = np.arange(len(row["total_per_entry_mean_s"]))
        ax.bar(x + (k - 0.5) * 0.38, [m or 0.0 for m in row["total_per_entry_mean_s"]], 0.38,
               yerr=[s or 0.0 for s in row["total_per_entry_std_s"]], color=_COLOURS[controller],
               capsize=3, label=f"{_NAMES[controller]} (harness)")
        paper = [m for m, _ in TABLE_II[controller][0]][:len(x)]
        ax.scatter(x + (k - 0.5) * 0.38, paper, marker="x", color="tab:red", zorder=3,
                   label="paper" if k == 0 else None)
        ax.set_xticks(x, [f"entry {i + 1}" for i in x])
    ax.set(ylabel="reach + insert time (s)", yscale="log", title="Target reaching (Table II)")
    ax.legend(fontsize=8)
    return _save(fig, path)
