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

The numbers are here and only here; the checks are C (`firmware_io._sigma7_wire`, issue 18),
which this module hands the numbers at import and whose checks it re-exports.
"""
from __future__ import annotations

import math

from firmware_io import _sigma7_wire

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

_sigma7_wire.set_limits(
    max_force=MAX_FORCE, max_torque=MAX_TORQUE, max_gripper_force=MAX_GRIPPER_FORCE,
    position_limit=POSITION_LIMIT, max_linear_velocity=MAX_LINEAR_VELOCITY,
    max_angular_velocity=MAX_ANGULAR_VELOCITY, max_gripper_velocity=MAX_GRIPPER_VELOCITY,
    gripper_angle_limit=GRIPPER_ANGLE_LIMIT,
)

#: (reason, sentence) for a FORCE payload (fx fy fz tx ty tz fg) beyond the device, else None
force_violation = _sigma7_wire.force_violation
#: (reason, sentence) for the 20 STATE values beyond what a sigma.7 can report, else None
state_violation = _sigma7_wire.state_violation
#: whether a handle position (3 numbers, m) leaves +-POSITION_LIMIT on some axis
beyond_stops = _sigma7_wire.beyond_stops
