# Under C-IAC: the teleoperation link's delay rises from 50 ms to 150 ms (budget 100 ms).
name: link-latency
description: latency on the teleoperation link beyond its 100 ms budget -> autonomy off (lambda 0)
base: target-reaching
controller: ciac
duration: 1.2
fault:
  kind: link_latency
  at: 0.6
  params: {delay: 0.15}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 0.152
  why: the first frame sent after the change arrives 150 ms later and is judged on arrival
