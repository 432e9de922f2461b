"""The target-reaching scenario schema (`task.kind: target_reaching`), task frame, SI units.

Documented with the file format in docs/scenarios.md.
"""
from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from harness.schema import FileModel


class ReachingTask(FileModel):
    """The paper's first study: entry points on a line at given distances from a start pose."""

    kind: Literal["target_reaching"] = "target_reaching"
    start: tuple[float, float, float] = Field(..., description="tool-tip start, task frame, m")
    direction: tuple[float, float, float] = Field((-1.0, 0.0, 0.0), description="of the entry line; any length but 0")
    distances: list[Annotated[float, Field(ge=0.0)]] = Field(
        ..., min_length=1, description="entry points from the start, along `direction`, m")
    surface_z: float = 0.0
    insert_depth: float = Field(0.003, ge=0.0, description="m below the surface")
    tolerance: float = Field(0.002, gt=0.0, description="m from an entry point that counts as reaching it")
    return_to_start: bool = True

    @model_validator(mode="after")
    def _direction_not_zero(self) -> ReachingTask:
        if not any(self.direction):
            raise ValueError("direction must not be (0, 0, 0)")
        return self
