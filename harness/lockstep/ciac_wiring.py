"""C-IAC on PSM1 from a scenario's `ciac` settings: one wiring for every task (harness side).

The task gives what differs: the entry points (task frame), the Positioning and Hand-off
heights, and where the surgeme comes from (the experimenter's console in target reaching;
the operator's ground truth or the online classifier in the suture). The confidence is the
linear ramp of the target-reaching study or the Beta model on the endoscope's marker
visibility, which needs the endoscope (and only then a frame timeout).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.surgeme import SurgemeSource
from harness.lockstep.rig import Rig
from harness.lockstep.settings import ScenarioBase

#: a camera frame older than this turns autonomy off (CiacConfig.frame_timeout), s
FRAME_TIMEOUT = 0.1


def psm1_ciac(scenario: ScenarioBase, rig: Rig, surgemes: SurgemeSource, entry_points: Sequence[Sequence[float]],
              positioning_height: float, handoff_height: float) -> CiacAssistance:
    """The `Assistance` of PSM1 for this scenario, plugged into `rig`'s teleoperation mapping."""
    settings = scenario.ciac
    beta = settings.confidence == "beta"
    if beta and not scenario.endoscope.enabled:
        raise ValueError("the Beta confidence needs the endoscope: set endoscope.enabled in the scenario "
                         "(or ciac.confidence: ramp)")
    config = CiacConfig(
        entry_points=tuple(tuple(float(v) for v in p) for p in entry_points),
        workspace_lo=settings.workspace_lo,
        workspace_hi=settings.workspace_hi,
        positioning_height=positioning_height,
        handoff_height=handoff_height,
        pull_height=settings.pull_height,
        dt=scenario.period,
        L1=settings.L1,
        L2=settings.L2,
        lead=settings.lead,
        turn_rate=settings.turn_rate,
        intent_backend=settings.intent_backend,
        frame_timeout=FRAME_TIMEOUT if beta else None,
        frame_period=1.0 / scenario.endoscope.camera.rate_hz,
    )
    if beta:
        confidence = BetaConfidence(settings.beta_window, settings.beta_w1, settings.beta_w0, 1.0, 1.0,
                                    settings.lam_max)
    else:
        confidence = LinearRampConfidence(settings.ramp_duration, settings.lam_max)
    T_psm_task = np.linalg.inv(scenario.scene.T_world_psm(1)) @ scenario.scene.T_world_task
    return CiacAssistance(CiacBlender(config, confidence), T_psm_task, surgemes, rig.controller.links[1].mapping)
