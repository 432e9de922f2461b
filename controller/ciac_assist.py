"""C-IAC inside `Controller.update`: the `Assistance` that reshapes PSM1's teleoperation target.

Teleoperation gives the operator's commanded tool pose in the PSM base frame; this
adapter expresses it in the task frame (through `T_psm_task`, from the camera-robot
registration and the ChArUco board in the lab, from the scene in the harness), lets the
`CiacBlender` blend it with the robot's target, and maps the result back. Only the tool
position is blended; the orientation is the operator's unless the orientation pedal has
C-IAC align the needle plane (Positioning and Push). The frame changes are the C leaves
frame_point, frame_vector, frame_rotation and frame_pose (controller._servo_math): as numpy
matrix products and slice assignments they were several calls a tick at a few
microseconds each.

`next_trial(now)` is the experimenter's console of the paper's target-reaching study: it
completes the current entry point and restarts the confidence (the linear ramp), so that
every trial gets the same assistance.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from controller._servo_math import frame_point, frame_pose, frame_rotation, frame_vector
from controller.ciac import CiacBlender
from controller.surgeme import SurgemeSource
from controller.teleop import TeleopMapping


class CiacAssistance:
    """C-IAC for one arm, plugged into the controller as its `Assistance`."""

    def __init__(
        self,
        blender: CiacBlender,
        T_psm_task: np.ndarray,
        surgemes: SurgemeSource,
        mapping: TeleopMapping,
    ) -> None:
        self.blender = blender
        self.T_psm_task = np.asarray(T_psm_task, dtype=float)
        self.T_task_psm = np.linalg.inv(self.T_psm_task)
        self.surgemes = surgemes
        self.mapping = mapping  # the teleoperation of this arm: master velocity -> tool velocity
        self._vision: tuple[bool, bool] | None = None
        self._started = False
        self._record: dict[str, Any] = {}

    def observe(self, keydot_seen: bool, charuco_seen: bool) -> None:
        """A new camera frame's marker visibility; consumed by the next tick."""
        self._vision = (bool(keydot_seen), bool(charuco_seen))

    def next_trial(self, now: float) -> None:
        """The experimenter's button: the next entry point, the confidence ramp restarted."""
        if self._started:
            self.blender.throws.advance()
        self.blender.confidence.reset(now)

    def target(
        self, now: float, arm: int, human: np.ndarray, measured: np.ndarray, master, live: bool = True,
        autonomy: bool = True,
    ) -> np.ndarray:
        """The blended tool pose; with `live` False (clutch, absent operator, held arm) C-IAC
        still takes its tick (confidence, camera timeout) but holds its target.

        With `autonomy` False (the controller's link or camera budget is broken) C-IAC takes
        its tick as on a lost link (its filter restarts when autonomy returns) and the
        operator's pose comes back unchanged: lambda 0, recorded as such."""
        T_task_psm = self.T_task_psm
        x_tool = frame_point(T_task_psm, measured[:3, 3])
        if not self._started:
            self.blender.reset(now, x_tool)
            self._started = True
        vision, self._vision = self._vision, None
        out = self.blender.step(
            now,
            frame_point(T_task_psm, human[:3, 3]),
            frame_vector(T_task_psm, self.mapping.velocity(np.asarray(master.linear_velocity, dtype=float))),
            x_tool,
            self.surgemes.current(now),
            vision=vision,
            orientation_pedal=bool(master.orientation_pedal),
            R_cmd=frame_rotation(T_task_psm, human),
            clutch=not live,
            link_ok=autonomy,
        )
        self._record = out.record
        if not autonomy:
            self._record["lambda"], self._record["lambda_axis"] = 0.0, [0.0, 0.0, 0.0]
            self._record["flags"].append("autonomy_off")
            return human
        return frame_pose(self.T_psm_task, human, out.target, out.orientation)

    def record(self) -> dict[str, Any]:
        return self._record
