"""The suture's numbers for C-IAC and its surgeme source without a recogniser.

The suture's C-IAC (built by `controller.system.build_system` from the rig's bench:
`harness.lockstep.scenario_bench`) is given the throws' entry points, the surgeme from the
online classifier or the operator's ground truth (no experimenter's button), and a
Positioning height that follows from the needle: the tool-tip height with the needle's tip
pressing `PRESS` into the tissue at the entry point in the insertion pose (the paper's
"tip touches the insertion point at a fixed height"; the scenario's
`ciac.positioning_height` is not used). `suture_numbers` gives them to the lock-step rig
and to the wall-clock emulate's bench file alike.
"""
from __future__ import annotations

from controller.surgeme import Surgeme
from harness.lockstep.scenario_bench import TaskNumbers
from harness.suture.world import PRESS, SutureWorld


class GroundTruthSurgemes:
    """The operator's own surgeme as the `SurgemeSource` (a perfect, instant recogniser).

    The rig's controller is built with it before the operator exists (the operator holds
    its hands aligned with the tools, which needs the rig): `operator` is set then."""

    def __init__(self) -> None:
        self.operator = None

    def current(self, now: float) -> Surgeme | None:
        operator = self.operator
        return None if operator is None or operator.done else operator.surgeme


def suture_numbers(world: SutureWorld, throws: int) -> TaskNumbers:
    """The entry points of `world`'s throws, the needle's Positioning height, the Hand-off height."""
    return TaskNumbers([throw.entry for throw in world.throws], float(world.throws[0].grasp[2]) - PRESS,
                       world.task.handoff_height, throws)
