# A well-formed frame (valid CRC) whose rotation matrix is scaled by 1.05.
name: sigma7-bad-rotation
description: non-orthonormal rotation in a master sample -> refused
base: target-reaching
duration: 0.8
fault: {kind: sigma7_bad_rotation, at: 0.5}
expect:
  any_of: [{reject: bad_rotation}]
  bound: 0.001
  why: refused in the poll of the tick it arrives
