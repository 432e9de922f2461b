# PSM1's servo follows with a 0.8 rad offset on the outer yaw (a slipping cable): the
# measured joint drifts away from the setpoint past the dVRK's 0.5 rad tolerance.
name: tracking-error
description: tracking error beyond the dVRK tolerance (0.5 rad yaw) -> FAULT
base: target-reaching
duration: 1.2
fault:
  kind: tracking_error
  at: 0.5
  params: {following_offset: [0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}
expect:
  any_of: [{state: FAULT}]
  bound: 0.006
  why: onset is the first tick the measured error exceeds the tolerance; FAULT after the monitor's persistence
