"""Where things stand in the emulated operating scene (world frame, z up, metres).

The task frame is the ChArUco board on the phantom (x along the wound, y across it in
the tissue plane, z out of the tissue). Both PSM bases sit at their remote centres of
motion above the phantom; the endoscope looks down on it. Every emulator and scenario
takes its poses from a `Scene`, so a scenario file can move any of them.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydantic import ConfigDict, Field

from harness.schema import FileModel

#: where each tool tip waits when no task holds it (world frame, m): over the phantom, in view, clear of the other
PARKED_TIPS = {1: np.array([0.08, -0.02, 0.02]), 2: np.array([-0.02, -0.03, 0.03])}


@lru_cache(maxsize=256)
def pose(xyz: tuple[float, float, float], rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A 4x4 pose from a translation and fixed-axis roll, pitch, yaw (rad), read-only.

    Kept per (xyz, rpy): a `Scene` is frozen, and its poses are asked for at every camera
    frame (scipy's Rotation made `ScenePoses.of_tools` cost 0.2 ms)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    T.flags.writeable = False
    return T


class Scene(FileModel):
    """Poses of the task frame, the two PSM bases and the endoscope in the world frame."""

    model_config = ConfigDict(frozen=True)

    task_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    psm1_xyz: tuple[float, float, float] = Field((0.10, -0.02, 0.12), description="right arm RCM")
    psm1_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    psm2_xyz: tuple[float, float, float] = Field((-0.04, -0.02, 0.12), description="left arm RCM")
    psm2_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # The endoscope looks obliquely at the phantom, 45 degrees from the vertical, from the
    # -x side, 0.2 m from the point (0.03, 0, 0): the wound line (task x) recedes in depth,
    # which is what makes the paper's reaching along it hard on a 2D display.
    camera_xyz: tuple[float, float, float] = Field(
        (0.03 - 0.2 * np.sqrt(0.5), 0.0, 0.2 * np.sqrt(0.5)), description="endoscope optical centre"
    )
    #: fixed-axis (roll, pitch, yaw): camera x = (x + z)/sqrt 2, camera y = -y, camera z = (x - z)/sqrt 2
    camera_rpy: tuple[float, float, float] = (np.pi, -np.pi / 4, 0.0)

    @property
    def T_world_task(self) -> np.ndarray:
        return pose(self.task_xyz)

    def T_world_psm(self, arm: int) -> np.ndarray:
        if arm == 1:
            return pose(self.psm1_xyz, self.psm1_rpy)
        if arm == 2:
            return pose(self.psm2_xyz, self.psm2_rpy)
        raise ValueError(f"arm must be 1 or 2, got {arm!r}")

    @property
    def T_world_camera(self) -> np.ndarray:
        return pose(self.camera_xyz, self.camera_rpy)

    def T_camera_psm(self, arm: int) -> np.ndarray:
        """A PSM base in the endoscope's frame: what the camera-to-robot registration measures."""
        return np.linalg.inv(self.T_world_camera) @ self.T_world_psm(arm)
