# The master reports its hand 5 cm away from one sample to the next (well-formed frames):
# through the 0.3 scale a 15 mm jump of the tool target in one tick.
name: master-pose-jump
description: jump of the commanded pose -> rate-limited and flagged, no step above the velocity bound
base: target-reaching
duration: 0.9
fault:
  kind: master_motion
  at: 0.5
  params: {jump: [0.05, 0.0, 0.0]}
expect:
  any_of: [{event: rate_limited}]
  bound: 0.001
  why: the rate limiter clips the first command after the jump, on that tick
