# The four-throw suture: PSM2 (the left hand's arm, the one that pulls the needle) stops
# sending HEARTBEAT frames at 1.0 s while its STATE frames continue.
name: suture-psm2-heartbeat-stopped
description: PSM2 heartbeat missing during the suture -> PSM2 FAULT, no motion frame after it
base: four-throw-suture
controller: ciac
duration: 1.6
fault:
  kind: psm_knob
  arm: 2
  at: 1.0
  params: {stop_heartbeat: true}
expect:
  any_of: [{state: FAULT}]
  bound: 0.112
  why: the 100 ms heartbeat timeout, measured from the last heartbeat (up to 10 ms before the knob), plus a tick
