# One CAN error frame on PSM1's bus.
name: can-error-frame
description: CAN error frame -> FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: bus_frames
  at: 0.5
  params: {error_frames: 1}
expect:
  any_of: [{state: FAULT}]
  bound: 0.001
  why: read and acted on in the tick it reaches the bus
