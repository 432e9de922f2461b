# A well-formed frame (valid CRC) whose position holds a NaN.
name: sigma7-non-finite
description: non-finite value in a master sample -> refused
base: target-reaching
duration: 0.8
fault: {kind: sigma7_non_finite, at: 0.5}
expect:
  any_of: [{reject: non_finite}]
  bound: 0.001
  why: refused in the poll of the tick it arrives; no NaN reaches a target
