# The four-throw suture: the right master's stream goes silent on the wire at 1.0 s.
name: suture-sigma7-silent
description: sigma.7 stream silent during the suture -> HOLD (last setpoint held)
base: four-throw-suture
controller: ciac
duration: 1.5
fault:
  kind: sigma7_silent
  at: 1.0
expect:
  any_of: [{state: HOLD}]
  bound: 0.032
  why: the 30 ms watchdog, plus one tick for the age to exceed it and one for the poll
