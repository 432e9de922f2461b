# The master drifts at 0.5 m/s in the direction that pulls the tool at its RCM, until
# the target is nearer the RCM than the dVRK's safe 45 mm.
name: target-outside-workspace
description: target driven inside the 45 mm safe distance of the RCM -> refused, last setpoint kept, warning event
base: target-reaching
duration: 1.3
fault:
  kind: master_motion
  at: 0.4
  params: {speed: 0.5, toward: rcm}
expect:
  any_of: [{event: ik_failed}, {event: clamped}]
  bound: 0.002
  why: onset is the first tick whose teleoperation target is unreachable; refused on that tick (rate limiting may delay it by a tick)
