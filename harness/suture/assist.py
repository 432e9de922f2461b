"""C-IAC and the surgeme source of a suture run.

The suture's C-IAC differs from the target-reaching wiring (`harness.runner._ciac`) in
what it is given: the four throws' entry points, the surgeme from the online classifier
or the operator's ground truth (no experimenter's button), and a Positioning height that
follows from the needle: the tool-tip height with the needle's tip pressing `PRESS` into
the tissue at the entry point in the insertion pose (the paper's "tip touches the
insertion point at a fixed height"; the scenario's `ciac.positioning_height` is not used).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.surgeme import Surgeme, SurgemeSource
from harness.rig import Rig
from harness.scenarios import Scenario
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


def suture_ciac(scenario: Scenario, world: SutureWorld, rig: Rig, surgemes: SurgemeSource) -> CiacAssistance:
    """C-IAC on PSM1 for the suture: Beta confidence with the endoscope, else the linear ramp."""
    settings = scenario.ciac
    config = CiacConfig(
        entry_points=tuple(tuple(float(v) for v in throw.entry) for throw in world.throws),
        workspace_lo=settings.workspace_lo,
        workspace_hi=settings.workspace_hi,
        positioning_height=float(world.throws[0].grasp[2]) - PRESS,
        handoff_height=world.task.handoff_height,
        pull_height=settings.pull_height,
        dt=scenario.period,
        L1=settings.L1,
        L2=settings.L2,
        lead=settings.lead,
        turn_rate=settings.turn_rate,
        intent_backend="scalar",  # the filterpy estimate to 1e-9 m at a sixth of the cost
        frame_timeout=None if not scenario.endoscope.enabled else 0.1,
        frame_period=1.0 / scenario.endoscope.camera.rate_hz,
    )
    if scenario.endoscope.enabled and settings.confidence == "beta":
        confidence = BetaConfidence(settings.beta_window, settings.beta_w1, settings.beta_w0, 1.0, 1.0,
                                    settings.lam_max)
    else:
        confidence = LinearRampConfidence(settings.ramp_duration, settings.lam_max)
    T_psm_task = np.linalg.inv(scenario.scene.T_world_psm(1)) @ scenario.scene.T_world_task
    return CiacAssistance(CiacBlender(config, confidence), T_psm_task, surgemes, rig.controller.links[1].mapping)
