"""One master-PSM pair as the controller holds it: devices, mapping, supervisor, monitors, command.

Kept apart from the control loop (controller.controller) so that the loop reads as the
sequence of decisions it makes each tick. The devices are typed by their contracts
(`HapticDevice`, `PsmJoints`), so a fake and the real client are interchangeable.
`sample_ok` checks a master sample's own validity (finite values, a proper rotation),
again here because not every master validates as `Sigma7Client`'s decoder does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.link_budget import LinkBudget
from controller.rate_limit import RateLimiter
from controller.safety import ArmHealth, ArmSupervisor
from controller.teleop import TeleopMapping
from controller.tracking import TrackingMonitor
from firmware_io.psm_bus import PsmJoints
from firmware_io.sigma7 import HapticDevice
from firmware_io.sigma7_frames import ORTHONORMAL_TOL, rotation_error


@dataclass(slots=True)
class ArmCommand:
    """The last joint setpoint sent to one arm; `values` is the same as 7 plain floats."""

    q: np.ndarray
    jaw: float
    values: list[float]
    pose: np.ndarray | None = None  # forward(q), computed when first needed
    wanted: list[float] | None = None  # the master rotation aligned with this pose (row-major)

    @classmethod
    def of(cls, values: list[float]) -> ArmCommand:
        return cls(np.array(values[:6]), values[6], values)


@dataclass
class ArmLink:
    """One master paired with one PSM, the mapping between them, and their monitors."""

    arm: int
    master: HapticDevice
    psm: PsmJoints
    mapping: TeleopMapping
    supervisor: ArmSupervisor
    command: ArmCommand | None = None
    enable_sent_at: float | None = None
    disable_sent: bool = False
    health: ArmHealth = field(default_factory=ArmHealth)
    limiter: RateLimiter = field(default_factory=RateLimiter)
    tracking: TrackingMonitor = field(default_factory=TrackingMonitor)
    budget: LinkBudget = field(default_factory=LinkBudget)
    sample: object = None  # the master sample judged last
    sample_ok: bool = False  # (its presence, clutch and validity are in `health`)
    # (master position and rotation bytes, gripper angle; the command they led to) of the last
    # unassisted servo that ended every event episode: the same sample again asks for exactly
    # that command (a still hand), so the controller repeats it without solving the IK again
    settled: tuple[tuple[bytes, bytes, float], ArmCommand] | None = None


def sample_ok(state) -> bool:
    """A master sample with finite values and an orthonormal, right-handed rotation."""
    p = state.position.tolist()
    if not (math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2])
            and math.isfinite(state.gripper_angle)):
        return False
    err, det = rotation_error(state.rotation)
    return err < ORTHONORMAL_TOL and det > 0.0
