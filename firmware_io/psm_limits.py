"""Joint names, limits and tracking tolerances of the Classic PSM with the large needle driver.

They live in the seam (firmware_io) because three parties must agree on them: the
client refuses setpoints outside them before they reach the bus, the PSM (or its
emulator) faults on them, and the controller's kinematics and supervisor check them.
Values are the dVRK's (DESIGN.md): limits in rad, and m for the insertion joint.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from firmware_io._psm_wire import JointLimits

JOINT_NAMES: tuple[str, ...] = (
    "outer_yaw",
    "outer_pitch",
    "outer_insertion",
    "outer_roll",
    "outer_wrist_pitch",
    "outer_wrist_yaw",
)
#: (lower, upper) per joint, in the order of JOINT_NAMES. Read-only.
JOINT_LIMITS: np.ndarray = np.array(
    [
        [-1.5883, 1.5883],
        [-0.925025, 0.925025],
        [0.0, 0.24],
        [-4.53786, 4.53786],
        [-1.39626, 1.39626],
        [-1.39626, 1.39626],
    ]
)
JOINT_LIMITS.flags.writeable = False
#: Jaw opening angle (lower, upper), rad.
JAW_LIMITS: tuple[float, float] = (-0.698, 1.396)
#: dVRK PID tracking tolerances |setpoint - measured| before the arm faults:
#: 0.5 rad yaw and pitch, 0.05 m insertion, 0.6 rad roll and wrist. Read-only.
TRACKING_TOLERANCE: np.ndarray = np.array([0.5, 0.5, 0.05, 0.6, 0.6, 0.6])
TRACKING_TOLERANCE.flags.writeable = False
#: Slack on the limits for values that went through float32 on the bus.
LIMIT_SLACK = 1e-6
_CHECKS = JointLimits((*JOINT_NAMES, "jaw"), (*JOINT_LIMITS[:, 0].tolist(), JAW_LIMITS[0]),
                      (*JOINT_LIMITS[:, 1].tolist(), JAW_LIMITS[1]), LIMIT_SLACK, TRACKING_TOLERANCE.tolist())

#: limit_violation(q, jaw) -> (index, sentence) of the first non-finite or out-of-limit value
#: (within LIMIT_SLACK), or None if all are fine. The index counts the six joints, then the
#: jaw (6), as on the bus; values of q past the six joints are not read (a bus frame's seven
#: values may be passed whole). Compiled: the client, the PSM and the controller check every ms.
limit_violation: Callable[[Sequence[float], float], tuple[int, str] | None] = _CHECKS.violation
#: tracking_violation(setpoint, measured) -> (joint, |setpoint - measured|) of the first of the
#: six joints beyond TRACKING_TOLERANCE, or None (the jaw, gripping, is not supervised).
tracking_violation: Callable[[Sequence[float], Sequence[float]], tuple[int, float] | None] = _CHECKS.tracking
