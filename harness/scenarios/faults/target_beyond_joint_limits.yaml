# The master's hand turns at 2 rad/s until the tool orientation needs a wrist joint
# beyond its +-1.396 rad limit.
name: target-beyond-joint-limits
description: target needing a wrist joint beyond its limit -> refused, last setpoint kept, warning event
base: target-reaching
duration: 1.5
fault:
  kind: master_motion
  at: 0.4
  params: {spin: 2.0, axis: [1.0, 0.0, 0.0]}
expect:
  any_of: [{event: ik_failed}, {event: clamped}]
  bound: 0.002
  why: onset is the first tick whose teleoperation target is unreachable; refused on that tick
