"""Traditional teleoperation mapping: master increments, scaled, seen through the camera.

As on the dVRK, motion is incremental: when teleoperation engages (or the clutch is
released) the current master and tool poses become the references, and from then on
the tool moves by the master's displacement scaled by `scale` (0.2 to 0.4) and rotated
from the master's frame into the PSM base frame through the camera frame, so that the
tool moves on the display as the hand moves. Orientation follows the master's rotation
increment expressed the same way; the jaw follows the gripper angle.
"""
from __future__ import annotations

import numpy as np

from controller._servo_math import teleop_target
from controller.kinematics import JAW_LIMITS

#: sigma.7 base axes (x towards the operator, y right, z up) in the camera's optical
#: frame (x right on the display, y down, z into the scene): pushing the hand forward
#: moves the tool into the scene, raising it moves the tool up the display.
R_CAMERA_MASTER = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])

SCALE_RANGE = (0.2, 0.4)


class TeleopMapping:
    """Maps one master's motion onto one PSM tool, incrementally from engagement."""

    def __init__(self, R_psm_camera: np.ndarray, scale: float = 0.3) -> None:
        if not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
            raise ValueError(f"teleoperation scale {scale} outside the dVRK range {SCALE_RANGE}")
        self.scale = scale
        self.R_psm_master = np.asarray(R_psm_camera, dtype=float) @ R_CAMERA_MASTER
        self._gain = scale * self.R_psm_master
        self._offset: np.ndarray | None = None  # set while engaged
        self._rotation_tail = np.eye(3)

    @property
    def engaged(self) -> bool:
        return self._offset is not None

    def engage(self, master_position: np.ndarray, master_rotation: np.ndarray, tool_pose: np.ndarray) -> None:
        """Take the current master and tool poses as the references of the next motion.

        With A = R_psm_master, the target is p = p_tool + s A (p_m - p_m,ref) and
        R = A (R_m R_m,ref^T) A^T R_tool; the constant parts are folded here so that a
        tick costs one matrix-vector and two matrix products.
        """
        A = self.R_psm_master
        tool = np.asarray(tool_pose, dtype=float)
        self._offset = tool[:3, 3] - self._gain @ np.asarray(master_position, dtype=float)
        self._rotation_tail = np.asarray(master_rotation, dtype=float).T @ A.T @ tool[:3, :3]

    def disengage(self) -> None:
        self._offset = None

    def target(self, master_position: np.ndarray, master_rotation: np.ndarray) -> np.ndarray:
        """The tool pose (4x4, PSM base frame) the master's current pose asks for."""
        if self._offset is None:
            raise RuntimeError("teleoperation is not engaged")
        return teleop_target(self._offset, self._gain, self.R_psm_master, self._rotation_tail, master_position,
                             master_rotation)

    def velocity(self, master_velocity: np.ndarray) -> np.ndarray:
        """The tool velocity (PSM base frame) a master velocity asks for (`.dot`: `@`'s BLAS
        call and bits, without its dispatch cost; see controller.paradigms)."""
        return self._gain.dot(master_velocity)

    @staticmethod
    def jaw(gripper_angle: float) -> float:
        """The PSM jaw angle for a master gripper angle, within the jaw limits."""
        angle, (low, high) = float(gripper_angle), JAW_LIMITS  # min(max(...)) spelled out: once a tick
        angle = low if low > angle else angle
        return high if high < angle else angle
