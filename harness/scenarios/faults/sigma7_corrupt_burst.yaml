# Every frame for 100 ms carries a CRC error: repeated integrity errors must hold the arm.
name: sigma7-corrupt-burst
description: repeated CRC errors (100 ms of corrupt frames) -> HOLD
base: target-reaching
duration: 0.9
fault:
  kind: sigma7_crc_burst
  at: 0.5
  params: {duration: 0.1}
expect:
  any_of: [{state: HOLD}]
  bound: 0.032
  why: the reject budget (3 integrity rejects) trips in 3 ms; the 30 ms watchdog is the backstop
