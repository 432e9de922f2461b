# One control-loop iteration takes 5 ms instead of 1 ms (more than twice the nominal).
name: loop-overrun
description: control loop overrun (period 5 ms, nominal 1 ms) -> error event
base: target-reaching
duration: 0.8
fault:
  kind: loop_overrun
  at: 0.5
  params: {period: 0.005}
expect:
  any_of: [{event: overrun}]
  bound: 0.001
  why: reported by the update that ran late
