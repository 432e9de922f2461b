"""The task plug-ins by a scenario's `task.kind`: how a command or a fault run picks its task.

Each entry runs its task's episode with the keywords every task takes (`controller`,
`hooks`, `out_dir`, `record_images`, `live`) and its own (the suture's `skill`, `model`,
`throws`), and writes and tabulates its result.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.exit_status import BadInput
from harness.reaching.report import result_table as reaching_table
from harness.reaching.report import write_report as write_reaching_report
from harness.reaching.runner import run_scenario
from harness.suture.report import result_table as suture_table
from harness.suture.report import write_suture_run_report
from harness.suture.runner import run_suture


@dataclass(frozen=True)
class TaskKind:
    """What a caller needs of one task: its episode, its report folder, its result table."""

    run: Callable[..., Any]  # (scenario, seed, *, controller, hooks, out_dir, record_images, live, **options)
    write_report: Callable[[Any, Path], Path]
    result_table: Callable[[Any], str]
    options: frozenset[str] = frozenset()  # the task's own keywords of `run`


TASK_KINDS: dict[str, TaskKind] = {
    "target_reaching": TaskKind(run_scenario, write_reaching_report, reaching_table),
    "four_throw_suture": TaskKind(run_suture, write_suture_run_report, suture_table,
                                  frozenset({"skill", "model", "throws"})),
}


def task_kind(kind: str) -> TaskKind:
    """The plug-in of a scenario's `task.kind`; `BadInput` for a kind no task implements."""
    try:
        return TASK_KINDS[kind]
    except KeyError:
        raise BadInput(f"task.kind: no task runs {kind!r}; known: {', '.join(sorted(TASK_KINDS))}") from None
