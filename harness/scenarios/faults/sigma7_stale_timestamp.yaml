# A frame with a new sequence number but a device timestamp 200 ms older than the last.
name: sigma7-stale-timestamp
description: stale device timestamp -> rejected
base: target-reaching
duration: 0.8
fault:
  kind: sigma7_stale_timestamp
  at: 0.5
  params: {age: 0.2}
expect:
  any_of: [{reject: stale_timestamp}]
  bound: 0.001
  why: refused in the poll of the tick it arrives
