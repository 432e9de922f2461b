# PSM1's node goes bus-off: error frames on three ticks, then it transmits nothing.
name: can-bus-off-psm
description: PSM node bus-off (error frames, then silence) -> FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: bus_frames
  at: 0.5
  params: {error_frames: 3, then_silent: true}
expect:
  any_of: [{state: FAULT}]
  bound: 0.001
  why: the first error frame faults the arm in the tick it is read
