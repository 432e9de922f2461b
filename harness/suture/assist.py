"""C-IAC and the surgeme source of a suture run.

The suture's C-IAC (`harness.lockstep.ciac_wiring.psm1_ciac`, as in target reaching) is given the
four throws' entry points, the surgeme from the online classifier or the operator's
ground truth (no experimenter's button), and a Positioning height that
follows from the needle: the tool-tip height with the needle's tip pressing `PRESS` into
the tissue at the entry point in the insertion pose (the paper's "tip touches the
insertion point at a fixed height"; the scenario's `ciac.positioning_height` is not used).
"""
from __future__ import annotations

from pathlib import Path

from controller.ciac_assist import CiacAssistance
from controller.surgeme import Surgeme, SurgemeSource
from harness.lockstep.ciac_wiring import psm1_ciac
from harness.lockstep.rig import Rig
from harness.lockstep.settings import ScenarioBase
from harness.suture.world import PRESS, SutureWorld


class GroundTruthSurgemes:
    """The operator's own surgeme as the `SurgemeSource` (a perfect, instant recogniser)."""

    def __init__(self, operator) -> None:
        self.operator = operator

    def current(self, now: float) -> Surgeme | None:
        return None if self.operator.done else self.operator.surgeme


def load_recogniser(path: Path):
    """The online classifier (Transformer + EMA 10 + threshold 0.8) from a model file."""
    from controller.recognition.model import load_model
    from controller.recognition.online import OnlineSurgemeClassifier

    return OnlineSurgemeClassifier(load_model(path))


def suture_ciac(scenario: ScenarioBase, world: SutureWorld, rig: Rig, surgemes: SurgemeSource) -> CiacAssistance:
    """C-IAC on PSM1 for the suture (`harness.lockstep.ciac_wiring`), at the needle's Positioning height."""
    return psm1_ciac(scenario, rig, surgemes, [throw.entry for throw in world.throws],
                     float(world.throws[0].grasp[2]) - PRESS, world.task.handoff_height)
