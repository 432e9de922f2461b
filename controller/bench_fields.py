"""What every section of a bench file shares: strictness, pose and rotation checks, field errors.

Both the device sections (controller.bench) and the system's sections
(controller.bench_sections) build on these, so a 4x4 pose is checked one way wherever it
appears and an error lands at the field that holds it.
"""
from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import ConfigDict, Field, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

#: every model of a bench file: unknown keys and NaN / inf are errors wherever they appear
STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
ROTATION_TOL = 1e-6
#: |translation| of a pose in the camera, m: the endoscope, the PSM bases and the pad share one table
MAX_CAMERA_DISTANCE = 5.0
#: an entry of a rotation matrix, with the slack that computed rotations carry (-1.0000000000000002)
Unit = Annotated[float, Field(ge=-1.0 - ROTATION_TOL, le=1.0 + ROTATION_TOL)]
Metres = Annotated[float, Field(ge=-MAX_CAMERA_DISTANCE, le=MAX_CAMERA_DISTANCE)]
Row3 = tuple[Unit, Unit, Unit]
Row4 = tuple[Unit, Unit, Unit, Metres]
Rotation3 = tuple[Row3, Row3, Row3]
Pose = tuple[Row4, Row4, Row4, Row4]


def field_error(field: str, message: str) -> ValidationError:
    """An error at `field` of the model being validated (pydantic prefixes the model's own path)."""
    return ValidationError.from_exception_data("bench", [InitErrorDetails(
        type=PydanticCustomError("bench_field", message), loc=(field,), input=None)])


def check_rotation(R: np.ndarray, name: str) -> None:
    """ValueError naming `name` unless R is a rotation (orthonormal, det +1, within ROTATION_TOL)."""
    error = float(np.abs(R @ R.T - np.eye(3)).max())
    if error > ROTATION_TOL or np.linalg.det(R) < 0.0:
        raise ValueError(f"{name} must be a rotation (orthonormal with det +1 within {ROTATION_TOL}); "
                         f"|R R^T - I| = {error:.2e}, det = {np.linalg.det(R):+.6f}")


def rigid_pose(value: tuple, name: str) -> tuple:
    """`value` if it is a rigid transform (last row 0 0 0 1, a rotation), else ValueError naming `name`.
    The translation's range is the `Metres` of each row."""
    T = np.array(value, dtype=float)
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} must end with the row [0, 0, 0, 1], got {T[3].tolist()}")
    check_rotation(T[:3, :3], f"the rotation of {name}")
    return value
