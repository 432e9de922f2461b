"""The C-IAC property suite (harness/fuzzing/confidence.py, ciac_machine.py) at a CI budget.

`ciac-harness fuzz confidence --examples N` runs the very same properties with a larger
budget. Derandomized: the same examples on every run.
"""
from __future__ import annotations

import pytest

from harness.fuzzing.budget import budget
from harness.fuzzing.ciac_machine import machine_test
from harness.fuzzing.confidence import PROPERTIES, FuzzStats, property_tests


@pytest.mark.parametrize("name", sorted(PROPERTIES))
def test_property(name: str) -> None:
    stats = FuzzStats()
    property_tests(stats, budget(150))[name]()
    assert stats.examples[name] >= 100  # the property really ran on many examples


def test_state_machine_over_the_blender() -> None:
    stats = FuzzStats()
    machine_test(stats, budget(25, steps=40))()
    assert stats.examples["state_machine"] >= 25 and stats.ticks > 1000
    assert stats.rules["time_steps"] > 0 and stats.rules["camera_frame"] > 0
    assert stats.lam_min >= 0.0 and stats.lam_max <= 1.0
