"""The task plug-ins by a scenario's `task.kind`: how a command or a fault run picks its task.

Each entry names, as `module:function` imported on use (python-can's interface table is
the model), its task's run, which takes the keywords every task takes (`controller`,
`hooks`, `out_dir`, `record_images`, `live`) and its own (the suture's `skill`, `model`,
`throws`), its report writer and its result table; so a fault run never loads the
plotting libraries, and a target-reaching run never the suture.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Any

from harness.exit_status import BadInput


def _load(target: str) -> Callable[..., Any]:
    module, name = target.split(":")
    return getattr(import_module(module), name)


@dataclass(frozen=True)
class TaskKind:
    """What a caller needs of one task: its run, its report folder, its result table."""

    runner: str  # module:function, (scenario, seed, *, controller, hooks, out_dir, record_images, live, **options)
    report: str  # module:function writing the report folder, (result, folder) -> folder
    table: str  # module:function giving the result table as Markdown, (result) -> str
    options: frozenset[str] = frozenset()  # the task's own keywords of `run`

    def run(self, scenario: Any, seed: int, **keywords: Any) -> Any:
        return _load(self.runner)(scenario, seed, **keywords)

    def write_report(self, result: Any, out_dir: Path) -> Path:
        return _load(self.report)(result, out_dir)

    def result_table(self, result: Any) -> str:
        return _load(self.table)(result)


TASK_KINDS: dict[str, TaskKind] = {
    "target_reaching": TaskKind("harness.reaching.runner:run_scenario", "harness.reaching.report:write_report",
                                "harness.reaching.report:result_table"),
    "four_throw_suture": TaskKind("harness.suture.runner:run_suture", "harness.suture.report:write_suture_run_report",
                                  "harness.suture.report:result_table", frozenset({"skill", "model", "throws"})),
}


def task_kind(kind: str) -> TaskKind:
    """The plug-in of a scenario's `task.kind`; `BadInput` for a kind no task implements."""
    try:
        return TASK_KINDS[kind]
    except KeyError:
        raise BadInput(f"task.kind: no task runs {kind!r}; known: {', '.join(sorted(TASK_KINDS))}") from None
