# The bench that `ciac-harness emulate` serves: every device on 127.0.0.1.
#
#   terminal 1:  ciac-harness emulate
#   terminal 2:  ciac-harness controller --bench harness/benches/emulated.yaml
#
# `emulate` binds exactly the ports named here (or free ones with --free-ports, writing
# the matching bench file with --ports-file). The rotations are those of the default
# emulated scene (harness/scene.py): the endoscope 45 degrees from the vertical, both
# PSM bases level. See docs/dry-run.md; harness/benches/lab-example.yaml is the lab's.
name: emulated
description: ciac-harness emulate on 127.0.0.1
masters:
  right:                      # drives PSM1
    backend: sigma7-tcp
    host: 127.0.0.1
    port: 47301
    watchdog: 0.03            # s without a master state before the arm holds (dVRK: 30 ms)
    connect_timeout: 2.0
  left:                       # drives PSM2
    backend: sigma7-tcp
    host: 127.0.0.1
    port: 47302
    watchdog: 0.03
    connect_timeout: 2.0
psms:
  psm1:
    backend: psm-can
    bus:                      # keyword arguments of can.Bus(...)
      interface: ciac-socketcand  # firmware_io.socketcand_bus, a client of the socketcand server that
      channel: psm1               # emulate runs; python-can's `socketcand` speaks the same bytes
      host: 127.0.0.1
      port: 29536
    R_camera_psm:
    - [0.707106781187, 0.0, 0.707106781187]
    - [0.0, -1.0, 0.0]
    - [0.707106781187, 0.0, -0.707106781187]
  psm2:
    backend: psm-can
    bus:
      interface: ciac-socketcand
      channel: psm2
      host: 127.0.0.1
      port: 29536
    R_camera_psm:
    - [0.707106781187, 0.0, 0.707106781187]
    - [0.0, -1.0, 0.0]
    - [0.707106781187, 0.0, -0.707106781187]
teleop:
  scale: 0.3                  # tool motion per master motion (dVRK: 0.2 to 0.4)
  heartbeat_timeout: 0.1      # s without a PSM heartbeat before FAULT
