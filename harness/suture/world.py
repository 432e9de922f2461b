"""The suturing phantom in the task frame: wound line, entry and exit points, insertion poses.

For throw j the needle's centre sits above the wound at C_j = (x_j, wound_y, h), with
h = sqrt(r^2 - bite^2), so that the needle's circle meets the tissue exactly at the entry
and exit points: a push that turns the needle about +x through C_j carries the tip from
one to the other along its own arc (the correct circular motion). The insertion pose is
the tool pose with the needle tip at the entry point and the needle plane perpendicular
to the wound (jaw axis along -x): the pose the operator aims for in Positioning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.scene import Scene
from harness.suture.needle import NeedleGeometry
from harness.suture.task import SutureTask

#: how far the needle tip presses into the tissue when it touches the entry mark (m): the
#: operator's touch-down aim, and C-IAC's Positioning height is the tool height for it
PRESS = 0.0005


def rotation_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class Throw:
    """One throw's marks and the insertion pose (task frame, m)."""

    index: int  # 1-based
    entry: np.ndarray
    exit: np.ndarray
    centre: np.ndarray
    grasp: np.ndarray  # tool tip (the needle's grasp point) with the tip at the entry
    R_insert: np.ndarray  # R_task_tool of the insertion pose


class SutureWorld:
    """Everything fixed about the phantom and the needle for one scenario."""

    def __init__(self, task: SutureTask, scene: Scene) -> None:
        self.task = task
        self.scene = scene
        settings = task.needle
        self.needle = NeedleGeometry(settings.radius, math.radians(settings.grasp_from_back_deg),
                                     math.radians(settings.centre_angle_deg))
        self.T_world_task = scene.T_world_task
        self.T_task_world = np.linalg.inv(self.T_world_task)
        r, b = settings.radius, task.bite
        self.centre_height = math.sqrt(r * r - b * b)
        #: needle turn from the tip at the entry to the tip at the exit, rad
        self.passage_angle = 2.0 * math.asin(b / r)
        self.push_angle = self.passage_angle + math.radians(task.protrusion_deg)
        self.throws = [self._throw(j, x) for j, x in enumerate(task.wound_x, start=1)]

    def _throw(self, j: int, x: float) -> Throw:
        task, geometry = self.task, self.needle
        y = task.wound_y
        entry = np.array([x, y - task.bite, 0.0])
        exit_ = np.array([x, y + task.bite, 0.0])
        centre = np.array([x, y, self.centre_height])
        # the tip is pi - beta of arc ahead of the grasp, in the push's sense (about +x)
        grasp = centre + rotation_x(-(math.pi - geometry.beta)) @ (entry - centre)
        w = (centre - grasp) / geometry.radius
        z_tool = np.array([-1.0, 0.0, 0.0])
        w_perp = np.cross(z_tool, w)
        g = geometry.gamma
        x_tool = math.cos(g) * w - math.sin(g) * w_perp
        y_tool = math.sin(g) * w + math.cos(g) * w_perp
        return Throw(j, entry, exit_, centre, grasp, np.column_stack([x_tool, y_tool, z_tool]))

    def to_world(self, p_task: np.ndarray) -> np.ndarray:
        return self.T_world_task[:3, :3] @ np.asarray(p_task, dtype=float) + self.T_world_task[:3, 3]

    def R_world(self, R_task: np.ndarray) -> np.ndarray:
        return self.T_world_task[:3, :3] @ R_task

    def handoff_point(self, j: int) -> np.ndarray:
        """Where the left hand brings the needle's grasp point after throw j: over x_{j+1}."""
        x = self.task.wound_x[min(j, len(self.task.wound_x) - 1)]
        return np.array([x, self.task.handoff_y, self.task.handoff_height])
