"""What a Force Dimension sigma.7 can render and report: the range every sigma.7 frame must keep.

The encoders refuse to put a value outside it on the wire (ValueError) and the decoder
refuses a received one (counted by the reason below), so neither a controller bug nor a
corrupted bridge can command 1e300 N or hand the controller a master 5 m away.

Source, for the forces: Force Dimension's published sigma.7 specifications (product page
and data sheet at forcedimension.com, "forces"): translation 20.0 N continuous, rotation
400 mN m, grasping +-8.0 N. Those three are the device's own limits.

The same sheet gives the workspace (translation diameter 190 mm x 130 mm, rotation
235 x 140 x 200 deg, grasping 25 mm) but no velocities and no gripper angle. The bounds
on what a STATE reports are therefore plausibility bounds, each far outside anything the
mechanism can do yet finite, so that nonsense is refused, not a hand that strays:
- position: 1 m along each axis of the device frame (origin at the workspace centre),
  about ten times the workspace radius. Not the workspace itself: a simulated operator
  that does not clutch (the harness's reaching operator) takes the handle 0.2 m out;
- linear velocity 10 m/s, angular and gripper velocity 50 rad/s: a hand's peaks are a few
  m/s and a few tens of rad/s;
- gripper angle: within a half turn either way, the most any hinge reading can be.
"""
from __future__ import annotations

import math

MAX_FORCE = 20.0  # N, |force| (data sheet: translation, continuous)
MAX_TORQUE = 0.4  # N m, |torque| (data sheet: rotation 400 mN m)
MAX_GRIPPER_FORCE = 8.0  # N, |gripper force| (data sheet: grasping +-8.0 N)

POSITION_LIMIT = 1.0  # m, |x|, |y|, |z| in the device frame
MAX_LINEAR_VELOCITY = 10.0  # m/s, |v|
MAX_ANGULAR_VELOCITY = 50.0  # rad/s, |omega|
MAX_GRIPPER_VELOCITY = 50.0  # rad/s
GRIPPER_ANGLE_LIMIT = math.pi  # rad, |gripper angle|

#: the reasons `force_violation` and `state_violation` give, as the decoder counts them
FORCE_REASONS = ("force_out_of_range", "torque_out_of_range", "gripper_force_out_of_range")
STATE_REASONS = ("position_out_of_range", "velocity_out_of_range", "gripper_angle_out_of_range")


def force_violation(values: tuple[float, ...] | list[float]) -> tuple[str, str] | None:
    """(reason, sentence) for a FORCE payload (fx fy fz tx ty tz fg) outside the device's range, else None.

    The values must be finite (the caller checks that first, under its own reason).
    """
    force, torque = math.hypot(*values[0:3]), math.hypot(*values[3:6])
    if force > MAX_FORCE:
        return "force_out_of_range", f"|force| = {force:.6g} N exceeds the sigma.7's {MAX_FORCE} N"
    if torque > MAX_TORQUE:
        return "torque_out_of_range", f"|torque| = {torque:.6g} N m exceeds the sigma.7's {MAX_TORQUE} N m"
    if abs(values[6]) > MAX_GRIPPER_FORCE:
        return ("gripper_force_out_of_range",
                f"gripper force {values[6]:.6g} N exceeds the sigma.7's +-{MAX_GRIPPER_FORCE} N")
    return None


def beyond_stops(position) -> bool:
    """Whether a handle position (3 numbers, m) leaves the mechanism's range (+-POSITION_LIMIT per axis)."""
    return max(abs(position[0]), abs(position[1]), abs(position[2])) > POSITION_LIMIT


def state_violation(values: tuple[float, ...] | list[float]) -> tuple[str, str] | None:
    """(reason, sentence) for STATE values (position 3, rotation 9, velocity 3, angular velocity 3,
    gripper angle, gripper velocity) outside what a sigma.7 can report, else None.

    The values must be finite (the caller checks that first, under its own reason).
    """
    if beyond_stops(values):
        return "position_out_of_range", f"position {list(values[0:3])} m leaves +-{POSITION_LIMIT} m"
    speed, spin = math.hypot(*values[12:15]), math.hypot(*values[15:18])
    if speed > MAX_LINEAR_VELOCITY:
        return "velocity_out_of_range", f"|linear velocity| = {speed:.6g} m/s exceeds {MAX_LINEAR_VELOCITY} m/s"
    if spin > MAX_ANGULAR_VELOCITY:
        return "velocity_out_of_range", f"|angular velocity| = {spin:.6g} rad/s exceeds {MAX_ANGULAR_VELOCITY} rad/s"
    if abs(values[19]) > MAX_GRIPPER_VELOCITY:
        return ("velocity_out_of_range",
                f"gripper velocity {values[19]:.6g} rad/s exceeds +-{MAX_GRIPPER_VELOCITY} rad/s")
    if abs(values[18]) > GRIPPER_ANGLE_LIMIT:
        return "gripper_angle_out_of_range", f"gripper angle {values[18]:.6g} rad leaves +-pi rad"
    return None
