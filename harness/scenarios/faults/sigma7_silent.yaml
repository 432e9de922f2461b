# The sigma.7 stream goes silent on the wire: from 0.6 s no byte reaches the controller.
name: sigma7-silent
description: sigma.7 stream silent past the 30 ms watchdog -> HOLD (last setpoint held)
base: target-reaching
duration: 1.0
fault:
  kind: sigma7_silent
  at: 0.6
expect:
  any_of: [{state: HOLD}]
  bound: 0.032
  why: the 30 ms watchdog, plus one tick for the age to exceed it and one for the poll
