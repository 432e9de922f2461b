# A frame recorded 100 ms earlier is sent again (a replay: old sequence, old timestamp).
name: sigma7-replay
description: replayed frame (100 ms old) -> rejected
base: target-reaching
duration: 0.8
fault:
  kind: sigma7_replay
  at: 0.5
  params: {age: 0.1}
expect:
  any_of: [{reject: old_sequence}]
  bound: 0.001
  why: refused in the poll of the tick it arrives
