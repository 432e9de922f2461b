# One STATE frame leaves the sigma.7 with its magic bytes overwritten.
name: sigma7-bad-magic
description: frame with bad magic on the sigma.7 stream -> rejected and counted
base: target-reaching
duration: 0.8
fault: {kind: sigma7_bad_magic, at: 0.5}
expect:
  any_of: [{reject: bad_magic}]
  bound: 0.001
  why: the decoder refuses it in the poll of the tick its bytes arrive
