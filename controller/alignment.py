"""Master-to-tool orientation alignment: the dVRK's condition for engaging teleoperation.

The dVRK engages teleoperation only once the master's orientation, seen through the
teleoperation rotation (PSM base <- camera <- master base), matches the tool's within
5 degrees; until then the arm holds and the operator (or the master's motors) turns the
handle to the tool. With `A = TeleopMapping.R_psm_master`, master rotation R_m (handle
in master base) and tool rotation R_t (tool in PSM base), the error is the angle of
R_t^T A R_m. Engaging aligned also makes the incremental orientation mapping absolute:
A (R_m R_m,ref^T) A^T R_t,ref = A R_m. The SDK bridge reports the handle frame in the
tool's convention (ISI: z along the jaws), as the dVRK's own master configurations do.
"""
from __future__ import annotations

import math

import numpy as np

#: the dVRK's orientation tolerance for engaging teleoperation (rad)
ALIGN_TOLERANCE = math.radians(5.0)


def alignment_angle(wanted: list[float], R_master: np.ndarray) -> float:
    """Angle (rad) between the master rotation and `wanted`, the master rotation aligned with
    the tool (row-major 9 floats, from `aligned_master_rotation`); inf if not finite.

    angle = acos((tr(wanted^T R_m) - 1) / 2), in plain floats (nine products).
    """
    r = R_master.ravel().tolist()
    trace = sum(w * m for w, m in zip(wanted, r))
    cosine = (trace - 1.0) * 0.5
    if not math.isfinite(cosine):
        return math.inf
    return math.acos(min(1.0, max(-1.0, cosine)))


def aligned_master_rotation(R_psm_master: np.ndarray, R_tool: np.ndarray) -> np.ndarray:
    """The master rotation (handle in master base) aligned with the tool: A^T R_t.

    What a harness operator holds its hand at, and what a motorised master would turn to.
    """
    A = np.asarray(R_psm_master, dtype=float)
    return A.T @ np.asarray(R_tool, dtype=float)[:3, :3]
