"""Kinematics of the Classic dVRK PSM with the large needle driver (modified DH).

The chain is the DH table of DESIGN.md: each link is RotX(alpha) TransX(a) RotZ(theta)
TransZ(d), followed by the fixed tool-tip rotation to the ISI convention. `forward` and
`inverse` are closed forms of that product (derived once, checked in the tests against
the plain matrix product and against pybullet), compiled in `controller._kinematics`
because the controller calls them every millisecond for both arms.

The tip lies on the wrist-yaw axis (the tool-tip offset has no translation), so the
inverse first finds the wrist-pitch centre on the shaft line through the RCM, which
fixes yaw, pitch and insertion; roll and the two wrist joints follow from the
orientation. The roll joint, whose range exceeds one turn, takes the turn nearest the
seed's. `inverse` raises `KinematicsError` for a non-finite pose, a pose nearer the RCM
than `SAFE_DISTANCE`, or one that needs a joint outside its limits (`check_limits`).
"""
from __future__ import annotations

import numpy as np

from controller._kinematics import DH_TABLE, SAFE_DISTANCE, KinematicsError, check_limits, forward, inverse
from controller._kinematics import TOOL_TIP_OFFSET as _TOOL_TIP_ROWS
from firmware_io.psm_limits import JAW_LIMITS, JOINT_LIMITS, JOINT_NAMES

__all__ = [
    "DH_TABLE", "JAW_LIMITS", "JOINT_LIMITS", "JOINT_NAMES", "SAFE_DISTANCE", "TOOL_TIP_OFFSET", "KinematicsError",
    "check_limits", "forward", "inverse",
]

#: The tool-tip frame in the wrist-yaw frame (4x4): a signed permutation, tip axes = (-z6, -x6, y6).
TOOL_TIP_OFFSET = np.array(_TOOL_TIP_ROWS)
