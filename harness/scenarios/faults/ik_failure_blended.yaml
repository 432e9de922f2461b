# Under C-IAC: the hand turns at 2 rad/s until the blended target needs a wrist joint
# beyond its limit, so the inverse kinematics fails on the blended target.
name: ik-failure-blended
description: inverse kinematics failing on C-IAC's blended target -> last setpoint kept, reported
base: target-reaching
controller: ciac
duration: 1.5
fault:
  kind: master_motion
  at: 0.4
  params: {spin: 2.0, axis: [1.0, 0.0, 0.0]}
expect:
  any_of: [{event: ik_failed}]
  bound: 0.005
  why: onset is the first tick whose human target is unreachable; the blend keeps the operator's orientation
