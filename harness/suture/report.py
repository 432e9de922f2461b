"""Report folder of a suture run: the metrics table, timeline.png and the common part
(`harness.lockstep.report_folder`: result.json, the endoscope contact sheet and lambda per
axis, summary.md).

The figure is the paper's Fig. 5(d, e) for one run: the ground-truth surgeme over time
with the classifier's prediction (when a model ran) and lambda below, and the two tool
tips' paths seen from above with the entry and exit marks.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.surgeme import Surgeme  # noqa: E402
from harness.atomic import save_png  # noqa: E402
from harness.lockstep.report_folder import fmt as _fmt  # noqa: E402
from harness.lockstep.report_folder import tool_tips, write_report_folder  # noqa: E402
from harness.suture.runner import SutureResult  # noqa: E402

#: the paper's Table III (novices: traditional, C-IAC), for the summary
PAPER_NOVICES = {"push_perpendicularity_deg": (28.83, 7.27), "total_time_s": (892.18, 652.55),
                 "throw_time_s": (222.70, 155.94)}


def result_table(result: SutureResult) -> str:
    """Per-surgeme and per-throw figures as Markdown (also what the CLI prints)."""
    perp = result.push_perpendicularity_deg
    lines = ["| metric | value |", "|---|---|"]
    lines.append(f"| throws completed | {result.throws_completed} |")
    lines.append(f"| total time (s) | {_fmt(result.total_time_s)} |")
    lines.append(f"| throw times (s) | {', '.join(_fmt(t) for t in result.throw_times_s) or '-'} |")
    for name, t in result.surgeme_times_s.items():
        lines.append(f"| {name} time (s) | {_fmt(t)} |")
    lines.append(f"| perpendicularity error in Push (deg) | mean {_fmt(perp['mean'])}, std {_fmt(perp['std'])}, "
                 f"max {_fmt(perp['max'])} |")
    lines.append(f"| online accuracy | {_fmt(result.online_accuracy, 3)} ({result.surgeme_source}) |")
    lam = result.lambda_stats
    lines.append(f"| lambda | mean {_fmt(lam['mean'])}, std {_fmt(lam['std'])}, min {_fmt(lam['min'])}, "
                 f"max {_fmt(lam['max'])} |")
    return "\n".join(lines)


def _plot(result: SutureResult, recording: Path, path: Path) -> None:
    tl = result.timeline
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    ax = axes[0]
    ax.step(tl["time"], tl["truth"], where="post", color="k", lw=1.2, label="ground truth")
    if (tl["predicted"] >= 0).any():
        ax.step(tl["time"], np.where(tl["predicted"] >= 0, tl["predicted"], np.nan), where="post",
                color="tab:red", lw=0.8, label="predicted")
    ax.set_yticks([int(s) for s in Surgeme], [s.label for s in Surgeme])
    ax.set(xlabel="time (s)", title=f"Surgemes and lambda ({result.controller}, {result.skill})")
    twin = ax.twinx()
    twin.plot(tl["time"], tl["lambda"], color="tab:blue", lw=0.8, label="lambda")
    twin.set(ylim=(-0.05, 1.05), ylabel="lambda")
    ax.legend(loc="upper left", fontsize=7)
    top = axes[1]
    if result.recording:
        tips = tool_tips(recording)
        for arm, colour in ((1, "tab:blue"), (2, "tab:orange")):
            if len(tips[arm]):
                data = tips[arm][:, 1:] * 1e3
                top.plot(data[:, 0], data[:, 1], color=colour, lw=0.7, label=f"PSM{arm} tip")
    marks = [(e["point"], e["kind"]) for e in result.needle_events if e["kind"] in ("inserted", "emerged")]
    for point, kind in marks:
        top.scatter(point[0] * 1e3, point[1] * 1e3, marker="x" if kind == "inserted" else "o", color="tab:red", s=16)
    top.set(xlabel="task x (mm)", ylabel="task y (mm)", title="Tool tips from above; needle entry x, exit o")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def write_suture_run_report(result: SutureResult, out_dir: Path) -> Path:
    """Write summary.md, result.json and timeline.png into `out_dir`; returns the folder."""
    trad, ciac = PAPER_NOVICES["push_perpendicularity_deg"]
    summary = [
        f"# {result.scenario}: {result.controller} teleoperation, {result.skill} operator, seed {result.seed}",
        "",
        result_table(result),
        "",
        f"- paper (Table III, novices): perpendicularity error in Push {trad} deg traditional, {ciac} deg C-IAC; "
        f"total time {PAPER_NOVICES['total_time_s'][0]} s and {PAPER_NOVICES['total_time_s'][1]} s "
        "(human participants; the simulated operator is much faster, compare directions only)",
        f"- simulated {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall: "
        f"{result.real_time_factor:.2f}x real time",
        f"- surgeme source for C-IAC: {result.surgeme_source}",
        f"- needle events: {len(result.needle_events)}; controller and safety events: {len(result.controller_events)}",
    ]
    return write_report_folder(out_dir, result.to_json(), summary, "timeline.png",
                               lambda recording, path: _plot(result, recording, path), recorded=bool(result.recording))
