"""The hypothesis settings every fuzz target runs under: derandomized, no database.

Derandomized so that the same budget draws the same examples on every machine (a CI
failure reproduces locally); no deadline, because the machine is shared and a slow
example is not a wrong one.
"""
from __future__ import annotations

from hypothesis import HealthCheck, Phase, settings


def budget(examples: int, steps: int = 50, shrink: bool = True) -> settings:
    """`examples` examples (state machines: runs of up to `steps` rules each); without
    `shrink` a failure is reported as found (shrinking a whole-controller run can take minutes)."""
    return settings(
        max_examples=examples,
        stateful_step_count=steps,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        phases=tuple(Phase) if shrink else tuple(p for p in Phase if p is not Phase.shrink),
    )
