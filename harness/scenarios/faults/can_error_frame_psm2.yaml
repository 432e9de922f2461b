# One CAN error frame on PSM2's bus (the left arm, parked and enabled while PSM1 reaches).
name: can-error-frame-psm2
description: CAN error frame on the other arm's bus -> that arm FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: bus_frames
  at: 0.5
  arm: 2
  params: {error_frames: 1}
expect:
  any_of: [{state: FAULT}]
  bound: 0.001
  why: read and acted on in the tick it reaches the bus
