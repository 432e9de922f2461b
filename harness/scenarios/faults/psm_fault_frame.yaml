# PSM1's e-stop is pressed (an ESTOP command on its bus): its firmware enters FAULT and
# sends its FAULT frame (code ESTOP), which the controller must act on.
name: psm-fault-frame
description: PSM fault frame (the firmware's, after an e-stop) -> FAULT, no motion frame after it
base: target-reaching
duration: 0.8
fault:
  kind: bus_frames
  at: 0.5
  params: {command: ESTOP}
expect:
  any_of: [{state: FAULT}]
  bound: 0.001
  why: the firmware faults in its cycle of that tick and the controller reads the FAULT frame in the same tick
