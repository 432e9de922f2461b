# One payload bit flipped on the wire, the CRC-32 left as the device computed it.
name: sigma7-bad-crc
description: CRC mismatch on one frame -> rejected and counted
base: target-reaching
duration: 0.8
fault: {kind: sigma7_bad_crc, at: 0.5}
expect:
  any_of: [{reject: bad_crc}]
  bound: 0.001
  why: refused in the poll of the tick its bytes arrive
