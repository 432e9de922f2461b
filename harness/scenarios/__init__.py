"""Scenario files (YAML) and their schema; `load_scenario` takes a name or a path.

`Scenario` is `harness.lockstep.settings.ScenarioBase` with the union of the task schemas,
each owned by its task package (`harness.reaching.task`, `harness.suture.task`).
"""
from __future__ import annotations

from pathlib import Path

from pydantic import Field

from harness.exit_status import BadInput
from harness.lockstep.settings import ScenarioBase
from harness.reaching.task import ReachingTask
from harness.schema import load_yaml_model
from harness.suture.task import SutureTask

SCENARIO_DIR = Path(__file__).parent


class Scenario(ScenarioBase):
    """A scenario file: the run's sections and one task, tagged by its `kind`."""

    task: ReachingTask | SutureTask = Field(..., discriminator="kind")


def scenario_path(name: str) -> Path:
    """The file of a bundled scenario (`target-reaching`), or a path: besides a bundled name,
    anything that exists, ends in .yaml/.yml or names a folder; `BadInput` for an unknown name."""
    candidate = Path(name)
    bundled = SCENARIO_DIR / f"{name.replace('-', '_')}.yaml"
    if len(candidate.parts) == 1 and not candidate.suffix and bundled.exists():
        return bundled
    if candidate.exists() or candidate.suffix in (".yaml", ".yml") or len(candidate.parts) > 1:
        return candidate
    known = sorted(p.stem.replace("_", "-") for p in SCENARIO_DIR.glob("*.yaml"))
    raise BadInput(f"no scenario {name!r}: bundled ones are {', '.join(known)}, or give a .yaml path")


def load_scenario(name: str, task: type[ReachingTask | SutureTask] | None = None) -> Scenario:
    """The scenario of a bundled name or a path, validated; with `task`, it must be of that
    kind. Anything wrong is one `BadInput` line naming the file and the field."""
    path = scenario_path(name)
    scenario = load_yaml_model(path, Scenario, "a scenario")
    if task is not None and not isinstance(scenario.task, task):
        expected = task.model_fields["kind"].default
        raise BadInput(f"{path}: task.kind: expected {expected}, got {scenario.task.kind}")
    return scenario
