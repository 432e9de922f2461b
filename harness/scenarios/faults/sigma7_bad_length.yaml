# One STATE frame whose header claims 8 more payload bytes than a STATE frame has.
name: sigma7-bad-length
description: frame with a wrong length field -> rejected and counted
base: target-reaching
duration: 0.8
fault: {kind: sigma7_bad_length, at: 0.5}
expect:
  any_of: [{reject: bad_length}]
  bound: 0.001
  why: refused in the poll of the tick its bytes arrive
