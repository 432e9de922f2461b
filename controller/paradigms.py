"""The paper's five shared-control paradigms, the per-axis blend, and needle-plane alignment.

Everything here is in the task frame (the ChArUco board on the phantom): x along the wound,
y across it in the tissue plane, z out of the tissue. Per surgeme the paradigm gives the
robot's own target tau_r and a per-axis mask saying on which axes the confidence lambda
acts (paper, section "Shared Control Paradigms"):

| surgeme     | tau_r                              | mask      |
|-------------|------------------------------------|-----------|
| Positioning | (tau_h x, tau_h y, z_pos)          | (0, 0, 1) |
| Push        | (x_j, tau_h y, tau_h z)            | (1, 0, 0) |
| Pull        | (x_{j+1}, y_hold, z_hold)          | (1, 1, 1) |
| Hand-off    | (x_{j+1}, tau_h y, z_handoff)      | (1, 0, 1) |
| Other       | tau_h                              | (0, 0, 0) |

x_j is the x of entry point j (1-based); at the last throw x_{j+1} is taken as x_N (there
is no next point: the robot keeps to the last one). In Pull the right hand is "kept steady
above the tissue": (y_hold, z_hold) is the tool's (y, z) when Pull began, with z raised to
at least `pull_height`; the caller latches it (`pull_hold`). On masked axes tau_r equals
tau_h, so it is always defined and finite.

The blend is tau = w tau_r + (1 - w) tau_h per axis with w = lambda * mask in [0, 1]. Where
w = 0 the result is tau_h exactly, and it is clipped to the interval between tau_r and tau_h
so that rounding can never place it outside (mathematically it never is).

Orientation (Positioning and Push, with the orientation pedal): the CHENA holds the needle
in a fixed plane of the tool, with unit normal `normal_tool` in the tool frame (default the
jaw axis z: the plane is perpendicular to the jaw). The needle plane is perpendicular to the
wound when that normal lies along the wound axis, n = R_task_tool normal_tool = +-x. The
goal is the rotation nearest the operator's commanded one with that property:
R_goal = A R_cmd, A the shortest-arc rotation taking n to sign(n_x) x (at most 90 degrees;
the rotation about the wound axis stays the operator's). `OrientationAligner` turns toward
a goal along the geodesic (slerp) at a bounded rate, so the tool never jumps.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller import _servo_math
from controller.surgeme import Surgeme
from firmware_io.sigma7_frames import rotation_error

Vec3 = tuple[float, float, float]

#: Per-axis masks of the five paradigms.
MASKS: dict[Surgeme, Vec3] = {
    Surgeme.POSITIONING: (0.0, 0.0, 1.0),
    Surgeme.PUSH: (1.0, 0.0, 0.0),
    Surgeme.PULL: (1.0, 1.0, 1.0),
    Surgeme.HAND_OFF: (1.0, 0.0, 1.0),
    Surgeme.OTHER: (0.0, 0.0, 0.0),
}
#: Paradigms in which the orientation pedal aligns the needle plane.
ALIGNING = frozenset({Surgeme.POSITIONING, Surgeme.PUSH})


@dataclass(frozen=True)
class TaskGeometry:
    """Where the robot's targets are: entry points and the paradigms' heights (task frame, m)."""

    entry_points: np.ndarray  # (N, 3)
    positioning_height: float
    handoff_height: float
    pull_height: float

    def __post_init__(self) -> None:
        points = np.asarray(self.entry_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 1:
            raise ValueError(f"entry_points must be an (N, 3) array with N >= 1, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("entry_points must be finite")
        for name in ("positioning_height", "handoff_height", "pull_height"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        points.flags.writeable = False
        object.__setattr__(self, "entry_points", points)
        object.__setattr__(self, "_entry_xs", tuple(points[:, 0].tolist()))

    @property
    def n_throws(self) -> int:
        return len(self.entry_points)

    def entry_x(self, j: int) -> float:
        """x of entry point j (1-based), with j past N read as N."""
        if j < 1:
            raise ValueError(f"entry points are numbered from 1, got j = {j}")
        return self._entry_xs[min(j, self.n_throws) - 1]


def pull_hold(x_tool: Sequence[float], geometry: TaskGeometry) -> tuple[float, float]:
    """(y_hold, z_hold) to latch when Pull begins: the tool's y, and its z but not below pull_height."""
    return float(x_tool[1]), max(float(x_tool[2]), geometry.pull_height)


def robot_target(
    paradigm: Surgeme, tau_h: Sequence[float], j: int, geometry: TaskGeometry, hold: tuple[float, float] | None = None
) -> tuple[Vec3, Vec3]:
    """(tau_r, mask) of `paradigm` for throw j, given the human target estimate tau_h (3,)."""
    x, y, z = float(tau_h[0]), float(tau_h[1]), float(tau_h[2])
    if paradigm == Surgeme.POSITIONING:
        z = geometry.positioning_height
    elif paradigm == Surgeme.PUSH:
        x = geometry.entry_x(j)
    elif paradigm == Surgeme.PULL:
        if hold is None:
            raise ValueError("Pull needs the (y, z) latched when it began (see pull_hold)")
        x, (y, z) = geometry.entry_x(j + 1), hold
    elif paradigm == Surgeme.HAND_OFF:
        x, z = geometry.entry_x(j + 1), geometry.handoff_height
    elif paradigm != Surgeme.OTHER:
        raise ValueError(f"unknown paradigm {paradigm!r}")
    return (x, y, z), MASKS[paradigm]


def blend_axis(tau_r: float, tau_h: float, weight: float) -> float:
    """w tau_r + (1 - w) tau_h for one axis, w in [0, 1]; exactly tau_h where w = 0."""
    if not 0.0 <= weight <= 1.0:
        raise ValueError(f"a blend weight must lie in [0, 1], got {weight!r}")
    if weight == 0.0:
        return tau_h
    mixed = weight * tau_r + (1.0 - weight) * tau_h
    return min(max(mixed, min(tau_r, tau_h)), max(tau_r, tau_h))


def blend(tau_r: Sequence[float], tau_h: Sequence[float], weight: Sequence[float]) -> np.ndarray:
    """`blend_axis` on each of the three axes."""
    return np.array([blend_axis(float(r), float(h), float(w)) for r, h, w in zip(tau_r, tau_h, weight, strict=True)])


def needle_normal(R_task_tool: np.ndarray, normal_tool: np.ndarray) -> tuple[float, float, float]:
    """The needle plane's unit normal in the task frame.

    The norm in floats, sqrt((x x + y y) + z z): numpy's for a 3-vector sums in that order
    (the same bits, measured), at a tenth of np.linalg.norm's cost."""
    x, y, z = R_task_tool.dot(normal_tool).tolist()
    norm = math.sqrt(x * x + y * y + z * z)
    return x / norm, y / norm, z / norm


def needle_plane_error(R_task_tool: np.ndarray, normal_tool: np.ndarray) -> float:
    """Angle (rad) between the needle plane and the plane perpendicular to the wound, in [0, pi/2]."""
    return math.acos(min(abs(needle_normal(R_task_tool, normal_tool)[0]), 1.0))


# The rotation arithmetic of the alignment, in C (controller._servo_math; its tests hold it to
# the Python it replaced, bit for bit): about 2.5 us a call each in Python, and the aligner
# calls them about three times a tick while the pedal aligns or the hand-back turns.
#   rotation_about(axis, angle) -> 3x3: Rodrigues, the rotation by angle (rad) about the unit axis.
#   axis_angle(R) -> ((x, y, z), angle): unit axis and angle in [0, pi] of a rotation, through its
#     quaternion (Shepperd); written out rather than scipy's Rotation, 0.2 ms a call on this
#     machine's class of CPU, too much at 1 kHz.
# The 3x3 products of a tick are `a.dot(b)`: numpy's `@` makes the same BLAS call (the same
# bits: 2.1 million random rotations, vectors and transposed views, none apart) with 0.6 us
# more of dispatch a call.
rotation_about = _servo_math.rotation_about
axis_angle = _servo_math.axis_angle


def needle_plane_goal(R_task_tool: np.ndarray, normal_tool: np.ndarray) -> np.ndarray:
    """The rotation nearest R_task_tool whose needle plane is perpendicular to the wound."""
    nx, ny, nz = needle_normal(R_task_tool, normal_tool)
    sign = 1.0 if nx >= 0.0 else -1.0
    # axis = n x (sign, 0, 0) = sign * (0, nz, -ny); |axis| = sin(angle), n . goal = |nx| = cos(angle)
    s = math.hypot(ny, nz)
    if s < 1e-15:
        return np.array(R_task_tool, dtype=float)
    return rotation_about((0.0, sign * nz / s, -sign * ny / s), math.atan2(s, abs(nx))).dot(R_task_tool)


def is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    """A finite 3x3 orthonormal matrix with determinant +1 (within tol)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        return False
    err, det = rotation_error(R)  # a non-finite entry makes err NaN or inf: not a rotation
    return err < tol and abs(det - 1.0) < tol


class OrientationAligner:
    """Turns a held orientation toward a goal along the geodesic at most `max_rate` rad/s."""

    def __init__(self, max_rate: float) -> None:
        if not (math.isfinite(max_rate) and max_rate > 0):
            raise ValueError(f"max_rate must be finite and > 0 rad/s, got {max_rate!r}")
        self.max_rate = float(max_rate)
        self.current: np.ndarray | None = None

    def step(self, start: np.ndarray, goal: np.ndarray, dt: float) -> np.ndarray:
        """Move toward `goal` for dt s, beginning at `start` if not already holding one."""
        if self.current is None:
            self.current = np.array(start, dtype=float)
        axis, angle = axis_angle(self.current.T.dot(goal))
        limit = self.max_rate * max(dt, 0.0)
        if angle <= limit:
            self.current = np.array(goal, dtype=float)
        else:
            self.current = self.current.dot(rotation_about(axis, limit))
        return self.current

    def angle_to(self, R: np.ndarray) -> float:
        """Geodesic angle (rad) from the held orientation to R (inf if none is held)."""
        if self.current is None:
            return math.inf
        return axis_angle(self.current.T.dot(R))[1]

    def release(self) -> None:
        self.current = None
