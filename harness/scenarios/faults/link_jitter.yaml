# Under C-IAC: from 0.6 s a queue on the teleoperation link builds up to 40 ms over
# 200 ms and drains, again and again (jitter as TCP has it: no reordering, no pause).
name: link-jitter
description: jitter on the teleoperation link beyond its 20 ms budget (40 ms delay swings) -> autonomy off (lambda 0)
base: target-reaching
controller: ciac
duration: 1.0
fault:
  kind: sigma7_jitter
  at: 0.6
  params: {swing: 0.04, period: 0.2}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 0.125
  why: the held delay passes the 20 ms budget half a swing in (100 ms) and that frame arrives 20 ms later, judged on arrival
