"""How a simulated operator's hand moves, shared by every task: reaction, Fitts' law timing,
perception noise (larger in depth on a 2D display), motor noise and physiological tremor.

The scenario's `operator` section is an `OperatorSkill`; the suture's skill levels
(`harness.suture.skill`) build on it.
"""
from __future__ import annotations

from pydantic import ConfigDict, Field

from harness.schema import FileModel

#: physiological tremor per hand axis: (frequency ratio, phase) around `tremor_frequency`
TREMOR_AXES = ((1.0, 0.0), (1.13, 1.0), (0.87, 2.0))


class OperatorSkill(FileModel):
    """How a simulated operator moves; defaults describe a novice on a 2D display."""

    model_config = ConfigDict(frozen=True)

    reaction_time: float = Field(0.25, ge=0)  # s, before each new submovement
    fitts_a: float = Field(0.35, ge=0)  # s
    fitts_b: float = Field(0.25, ge=0)  # s per bit
    target_width: float = Field(0.002, gt=0)  # m, the width in Fitts' law
    tolerance: float = Field(0.0015, gt=0)  # m, when the operator judges a target reached
    # The tool is judged relative to the target mark on the tissue, so perception errors
    # grow with the separation (Weber-like) on top of a floor; along the line of sight they
    # are several times larger than across the image (a 2D display has no stereo depth).
    lateral_noise: float = Field(0.0002, ge=0)  # m, std across the image at zero separation
    lateral_slope: float = Field(0.03, ge=0)  # extra std across the image per metre of separation
    depth_noise: float = Field(0.0012, ge=0)  # m, std along the line of sight at zero separation
    depth_slope: float = Field(0.25, ge=0)  # extra std along the line of sight per metre of separation
    contact_noise: float = Field(0.0005, ge=0)  # m, std of perceived depth once inserting (tissue deformation is visible)
    motor_noise: float = Field(0.08, ge=0)  # std of the endpoint error, as a fraction of the displacement
    tremor_amplitude: float = Field(0.0003, ge=0)  # m at the hand
    tremor_frequency: float = Field(9.0, ge=0)  # Hz
    correction_gain: float = Field(0.9, gt=0, le=1)  # fraction of the perceived error a correction removes
    dwell: float = Field(0.3, ge=0)  # s the tool must look on target before the next phase
