"""Skill levels of a simulated suturing operator: novice, intermediate, expert.

A level is the reaching model's `OperatorSkill` (Fitts' law timing, reaction time,
perception noise that is several times larger in depth on a 2D display, motor noise,
tremor) plus what suturing adds: how well the needle's orientation is judged on the
2D display (a tilt out of the image plane is far harder to see than a rotation within
it), how far off the operator's own axis of the circular push is, how fast the needle is
driven, hesitation before a new gesture, the leak of one hand's motion into the other
(bimanual coupling) and the time to open or close a gripper.

The numbers are plausible for the setting, not fitted to any outcome: the reaching part
follows the target-reaching model; orientation judgement errors of about 6-9 degrees
(one axis, out of the image) on a monocular display, with an acceptance tolerance a
little above the noise (an operator who cannot see finer stops correcting), and a few
percent of bimanual coupling. The paper's participants were all new to robotic suturing,
so the levels differ less in what they see than in how they move. Experts move faster, see and act more
precisely and hesitate less; nothing here knows which controller runs.
"""
from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from harness.operators.skill import OperatorSkill

SkillLevel = Literal["novice", "intermediate", "expert"]


class SutureSkill(BaseModel):
    """How a simulated operator sutures (SI units, angles in rad)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    reach: OperatorSkill = OperatorSkill()
    orientation_noise_depth: float = Field(math.radians(9.0), ge=0, description="std of a perceived out-of-image tilt")
    orientation_noise_image: float = Field(math.radians(3.0), ge=0, description="std of a perceived in-image rotation")
    orientation_tolerance: float = Field(math.radians(16.0), gt=0, description="orientation error accepted as aligned")
    perception_time: float = Field(1.5, gt=0, description="s over which a misjudgement on the display persists")
    rotation_a: float = Field(0.3, ge=0, description="s, fixed part of a wrist rotation's duration")
    rotation_rate: float = Field(1.2, gt=0, description="rad/s, mean rate of a deliberate wrist rotation")
    rotation_motor_noise: float = Field(0.10, ge=0, description="std of a rotation's error, fraction of its angle")
    push_rate: float = Field(0.30, gt=0, description="rad/s, mean turn rate of the needle in Push")
    push_axis_error: float = Field(math.radians(8.0), ge=0, description="std of the push axis's tilt off the wound axis")
    hover: float = Field(0.006, ge=0, description="m above the entry point before touching down")
    hold_tolerance: float = Field(0.003, gt=0, description="drift of a holding hand tolerated before a correction, m")
    hesitation_probability: float = Field(0.3, ge=0, le=1, description="chance of a pause before a new gesture")
    hesitation_mean: float = Field(1.2, ge=0, description="s, mean of an exponential pause")
    coupling: float = Field(0.12, ge=0, le=1, description="fraction of the left hand's motion leaking into the right")
    grip_time: float = Field(0.5, gt=0, description="s to open or close a gripper")


SKILLS: dict[str, SutureSkill] = {
    "novice": SutureSkill(reach=OperatorSkill(reaction_time=0.3)),
    "intermediate": SutureSkill(
        reach=OperatorSkill(reaction_time=0.25, fitts_a=0.3, fitts_b=0.2, tolerance=0.0012, lateral_noise=0.0002,
                            depth_noise=0.001, depth_slope=0.2, motor_noise=0.065, tremor_amplitude=0.00025),
        orientation_noise_depth=math.radians(7.0), orientation_noise_image=math.radians(2.5),
        orientation_tolerance=math.radians(13.0), rotation_rate=1.5, rotation_motor_noise=0.08, push_rate=0.36,
        push_axis_error=math.radians(6.0), hold_tolerance=0.0025, hesitation_probability=0.15, hesitation_mean=0.8,
        coupling=0.08, grip_time=0.4,
    ),
    "expert": SutureSkill(
        reach=OperatorSkill(reaction_time=0.2, fitts_a=0.25, fitts_b=0.15, tolerance=0.001, lateral_noise=0.00015,
                            depth_noise=0.0008, depth_slope=0.15, motor_noise=0.05, tremor_amplitude=0.0002),
        orientation_noise_depth=math.radians(6.0), orientation_noise_image=math.radians(2.0),
        orientation_tolerance=math.radians(11.0), rotation_rate=1.8, rotation_motor_noise=0.06, push_rate=0.42,
        push_axis_error=math.radians(4.0), hold_tolerance=0.002, hesitation_probability=0.05, hesitation_mean=0.5,
        coupling=0.05, grip_time=0.3,
    ),
}


def skill_level(name: str) -> SutureSkill:
    """The preset of a named level, with a clear error for an unknown one."""
    try:
        return SKILLS[name]
    except KeyError:
        raise ValueError(f"unknown skill {name!r}: one of {sorted(SKILLS)}") from None
