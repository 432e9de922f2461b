"""What every task's report folder holds, written once: result.json, the task's figure, the
pictures of `harness.report_pictures` and summary.md, each written atomically (the folder
itself is replaced whole by `ciac-harness run`, `harness.atomic.atomic_folder`).

Figures read the recording in the folder (a run's report folder holds it), not the
result's `recording`, which may already name the folder this one is about to become.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from harness.atomic import write_atomic
from harness.recording import RECORDING, read_messages
from harness.report_pictures import write_pictures


def fmt(value: float | None, digits: int = 2) -> str:
    """A figure for a table: `-` when there is none (None or NaN)."""
    return "-" if value is None or value != value else f"{value:.{digits}f}"


def tool_tips(recording: Path) -> dict[int, np.ndarray]:
    """Per arm, the true tool tip over the run as rows (time s, x, y, z m, world frame)."""
    tips: dict[int, list] = {1: [], 2: []}
    for topic, t, payload in read_messages(recording, {"/psm1/tool_world_truth", "/psm2/tool_world_truth"}):
        for arm in (1, 2):
            if topic == f"/psm{arm}/tool_world_truth":
                tips[arm].append((t, *np.asarray(payload["T"])[:3, 3]))
    return {arm: np.array(rows) if rows else np.zeros((0, 4)) for arm, rows in tips.items()}


def write_report_folder(out_dir: Path, result_json: dict, summary: Sequence[str], figure: str,
                        plot: Callable[[Path, Path], None] | None, recorded: bool) -> Path:
    """Write result.json, `figure` (by `plot(recording, path)`, when given), the pictures
    (when the run was `recorded`) and summary.md (`summary`, then the list of what the
    folder holds) into `out_dir`; returns the folder."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "result.json", json.dumps(result_json, indent=2).encode())
    figures = []
    if plot is not None:
        plot(out_dir / RECORDING, out_dir / figure)
        figures.append(figure)
    if recorded:
        figures += write_pictures(out_dir / RECORDING, out_dir)
    lines = [*summary, "", "Recording: `run.mcap` (opens in Foxglove; layout in docs/foxglove/). Figures: "
             + ", ".join(f"`{name}`" for name in figures) + "."]
    write_atomic(out_dir / "summary.md", ("\n".join(lines) + "\n").encode())
    return out_dir
