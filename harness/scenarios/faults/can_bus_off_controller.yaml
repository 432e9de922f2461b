# The controller's own CAN node goes bus-off: every send and receive on it fails.
name: can-bus-off-controller
description: controller node bus-off (sends refused) -> FAULT
base: target-reaching
duration: 0.8
fault: {kind: controller_bus_off, at: 0.5}
expect:
  any_of: [{state: FAULT}]
  bound: 0.004
  why: sends refused on 3 ticks in a row (send_error_ticks)
