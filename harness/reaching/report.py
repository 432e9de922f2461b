"""Report folder of a target-reaching run: the per-entry-point table, trajectory.png (the
tool tips from above and their height) and the common part (`harness.lockstep.report_folder`:
result.json, the endoscope contact sheet and lambda timeline, summary.md).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from harness.atomic import save_png  # noqa: E402
from harness.lockstep.report_folder import fmt, tool_tips, write_report_folder  # noqa: E402
from harness.reaching.runner import RunResult  # noqa: E402


def result_table(result: RunResult) -> str:
    """The per-entry-point table as Markdown (also what the CLI prints)."""
    lines = [
        "| entry point | distance (mm) | reach time (s) | reach + insert time (s) | lateral error (mm) | depth (mm) "
        "| submovements | success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in result.entry_points:
        lines.append(
            f"| {e.label} | {e.distance_mm:.0f} | {fmt(e.reach_time_s)} | {fmt(e.trial_time_s)} | "
            f"{fmt(e.lateral_error_mm)} | {fmt(e.depth_mm)} | {e.submovements} | {'yes' if e.success else 'no'} |"
        )
    return "\n".join(lines)


def _plot(recording: Path, result: RunResult, path: Path) -> None:
    tips = tool_tips(recording)
    fig, (top, height) = plt.subplots(1, 2, figsize=(11, 4.2))
    for arm, colour in ((1, "tab:blue"), (2, "tab:orange")):
        data = tips[arm]
        if len(data):
            top.plot(data[:, 1] * 1e3, data[:, 2] * 1e3, color=colour, lw=0.8, label=f"PSM{arm} tip")
            height.plot(data[:, 0], data[:, 3] * 1e3, color=colour, lw=0.8, label=f"PSM{arm} tip")
    marks = np.array([e.point_mm for e in result.entry_points])
    if len(marks):
        top.scatter(marks[:, 0], marks[:, 1], marker="x", color="tab:red", zorder=3, label="entry points")
        for e in result.entry_points:
            height.axhline(e.point_mm[2], color="tab:red", lw=0.5, ls=":")
    top.set(xlabel="world x (mm)", ylabel="world y (mm)", title="Tool tips, top view (ground truth)")
    top.set_aspect("equal", adjustable="datalim")
    height.set(xlabel="time (s)", ylabel="world z (mm)", title="Tool tip height")
    top.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def write_report(result: RunResult, out_dir: Path) -> Path:
    """Write summary.md, result.json and trajectory.png (of a recorded run) into `out_dir`;
    returns the folder."""
    data = result.to_json()
    summary = [
        f"# {result.scenario}: {result.controller} teleoperation, seed {result.seed}",
        "",
        result_table(result),
        "",
        f"- mean reach + insert time: {fmt(data['mean_trial_time_s'])} s "
        "(paper, Table II: 61.9 s traditional, 36.1 s C-IAC, with human novices)",
        f"- simulated {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall: "
        f"{result.real_time_factor:.1f}x real time, {result.ticks} ticks",
        f"- command digest (SHA-256 of every joint command): `{result.command_digest}`",
        f"- safety and controller events: {len(result.events)}",
    ]
    plot = (lambda recording, path: _plot(recording, result, path)) if result.recording else None
    return write_report_folder(out_dir, data, summary, "trajectory.png", plot, recorded=bool(result.recording))
