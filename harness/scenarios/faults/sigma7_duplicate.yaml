# One frame written twice: the second copy repeats the sequence number.
name: sigma7-duplicate
description: duplicated sequence number -> rejected
base: target-reaching
duration: 0.8
fault: {kind: sigma7_duplicate, at: 0.5}
expect:
  any_of: [{reject: duplicate_sequence}]
  bound: 0.001
  why: refused in the poll of the tick it arrives
