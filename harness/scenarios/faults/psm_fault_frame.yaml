# A FAULT frame (code WATCHDOG) on PSM1's bus, as its firmware sends it.
name: psm-fault-frame
description: PSM fault frame -> FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: bus_frames
  at: 0.5
  params: {fault_code: WATCHDOG}
expect:
  any_of: [{state: FAULT}]
  bound: 0.001
  why: read and acted on in the tick it reaches the bus
