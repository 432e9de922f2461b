# PSM1 is power-cycled: its heartbeat reports BOOT, then DISABLED.
name: psm-reboot
description: PSM boot-up (power cycle) -> FAULT, no motion frame after it
base: target-reaching
duration: 0.9
fault: {kind: psm_reboot, at: 0.6}
expect:
  any_of: [{state: FAULT}]
  bound: 0.011
  why: the first BOOT heartbeat follows within one 10 ms heartbeat period and is acted on in that tick
