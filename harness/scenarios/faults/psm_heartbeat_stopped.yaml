# PSM1's firmware stops sending HEARTBEAT frames (its STATE frames continue).
name: psm-heartbeat-stopped
description: PSM heartbeat missing past the 100 ms timeout -> FAULT, no motion frame after it
base: target-reaching
duration: 1.0
fault:
  kind: psm_knob
  at: 0.6
  params: {stop_heartbeat: true}
expect:
  any_of: [{state: FAULT}]
  bound: 0.112
  why: the 100 ms heartbeat timeout, measured from the last heartbeat (up to 10 ms before the knob), plus a tick
