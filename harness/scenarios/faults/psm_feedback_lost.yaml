# PSM1's firmware stops publishing STATE frames (its heartbeats continue).
name: psm-feedback-lost
description: PSM joint feedback missing past the 100 ms state timeout -> FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: psm_knob
  at: 0.5
  params: {drop_feedback: true}
expect:
  any_of: [{state: FAULT}]
  bound: 0.102
  why: the 100 ms state timeout from the last STATE (one tick before the knob), plus a tick
