"""Tool-tip motion of a PSM from successive measured poses, for the surgeme recogniser.

The recogniser takes, per device, linear and angular velocity and the gripper angle (the
JIGSAWS columns). The sigma.7 reports its own velocities; a PSM reports joints, so its
tool velocities are the finite difference of the measured tool pose between the
recogniser's 20 Hz samples: cheap, and what the dVRK's own Cartesian velocity estimate
approximates at that rate.
"""
from __future__ import annotations

import numpy as np

from controller._kinematics import rotation_vector_between


class ToolMotion:
    """Linear velocity (m/s), angular velocity (rad/s) and jaw angle of one PSM's tool."""

    def __init__(self) -> None:
        self.linear_velocity = np.zeros(3)
        self.angular_velocity = np.zeros(3)
        self.gripper_angle = 0.0
        self._last: tuple[float, np.ndarray] | None = None

    def sample(self, now: float, T_tool: np.ndarray, jaw: float) -> "ToolMotion":
        """Take the pose at `now`; velocities are over the interval since the previous sample."""
        if self._last is not None and now > self._last[0]:
            t0, T0 = self._last
            dt = now - t0
            self.linear_velocity = (T_tool[:3, 3] - T0[:3, 3]) / dt
            self.angular_velocity = rotation_vector_between(T_tool, T0) / dt
        self.gripper_angle = float(jaw)
        self._last = (now, np.array(T_tool, dtype=float))
        return self
