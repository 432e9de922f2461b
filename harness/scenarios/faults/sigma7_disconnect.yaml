# The sigma.7 bridge resets its TCP connection (a crash of the device side).
name: sigma7-disconnect
description: sigma.7 connection reset -> HOLD (last setpoint held), no crash
base: target-reaching
duration: 0.8
fault:
  kind: sigma7_disconnect
  at: 0.5
  params: {reset: true}
expect:
  any_of: [{state: HOLD}]
  bound: 0.032
  why: "a lost link is a silent master to the supervisor: the 30 ms watchdog, plus a tick"
