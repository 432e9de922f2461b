# An example bench for a real dVRK lab: configuration only, nothing in it is emulated.
# Copy it, put in your hosts, interfaces and registration, then:
#
#   ciac-harness controller --bench my-lab.yaml
#
# Masters. Each sigma.7 sits beside a bridge process built on the Force Dimension SDK
# (dhdGetPositionAndOrientationFrame, dhdGetLinearVelocity, dhdGetAngularVelocityRad,
# dhdGetGripperAngleRad, dhdGetButtonMask; dhdSetForceAndTorqueAndGripperForce) that
# streams STATE frames at 1 kHz as docs/protocols.md describes. Off loopback the link
# must be authenticated with a pre-shared key (docs/security.md): give key_file (mode
# 600) or key_env (the name of an environment variable that holds it).
#
# PSMs. Each arm's joint bus is a SocketCAN CAN FD interface carrying the frames of
# firmware_io/psm.dbc. The bus: block is handed to can.Bus(**bus) as it stands, so any
# python-can interface option goes there. Bring the interfaces up first, e.g.
#   sudo ip link set can0 up type can bitrate 1000000 dbitrate 5000000 fd on
# socketcand works too (interface: socketcand, host, port), on loopback only: it has no
# authentication. udp_multicast is refused.
#
# Camera. Either R_camera_psm (rotation of the PSM base in the endoscope frame; all that
# traditional teleoperation needs) or the full T_camera_psm from a registration
# (controller.registration: Registration.T_camera_psm). The numbers below are those of
# the emulated scene; replace them with your own.
name: lab-example
description: two sigma.7 bridges on the lab network, PSM1 on can0, PSM2 on can1
masters:
  right:                        # drives PSM1
    backend: sigma7-tcp
    host: 192.168.10.21         # the right sigma.7's bridge host
    port: 47301
    watchdog: 0.03              # s without a master state before the arm holds (dVRK: 30 ms)
    connect_timeout: 2.0
    key_file: /etc/ciac/sigma7-right.key
  left:                         # drives PSM2
    backend: sigma7-tcp
    host: 192.168.10.22
    port: 47301
    watchdog: 0.03
    key_env: CIAC_SIGMA7_LEFT_KEY
psms:
  psm1:
    backend: psm-can
    bus: {interface: socketcan, channel: can0, fd: true}
    T_camera_psm:               # from registration, m
    - [0.707106781187, 0.0, 0.707106781187, 0.134350288425]
    - [0.0, -1.0, 0.0, 0.02]
    - [0.707106781187, 0.0, -0.707106781187, 0.164644660941]
    - [0.0, 0.0, 0.0, 1.0]
  psm2:
    backend: psm-can
    bus: {interface: socketcan, channel: can1, fd: true}
    R_camera_psm:               # rotation only
    - [0.707106781187, 0.0, 0.707106781187]
    - [0.0, -1.0, 0.0]
    - [0.707106781187, 0.0, -0.707106781187]
teleop:
  scale: 0.3                    # tool motion per master motion (dVRK: 0.2 to 0.4)
  heartbeat_timeout: 0.1        # s without a PSM heartbeat before FAULT
#
# The paper's whole system (C-IAC with the endoscope and the online recogniser): uncomment
# and fill in from your setup (docs/dry-run.md, "The paper's system in the lab").
#
# camera:
#   source: 0                     # V4L2 device index; or a GStreamer pipeline / URL string
#   api: v4l2                     # any | ffmpeg | gstreamer | v4l2
#   rate_hz: 30.0
#   width: 640
#   height: 480
#   calibration_file: endoscope-calibration.yaml   # ciac-harness camera calibrate
#   T_camera_psm1:                # ciac-harness camera register
#   - [0.707106781187, 0.0, 0.707106781187, 0.134350288425]
#   - [0.0, -1.0, 0.0, 0.02]
#   - [0.707106781187, 0.0, -0.707106781187, 0.164644660941]
#   - [0.0, 0.0, 0.0, 1.0]
# task:
#   T_camera_task:                # ciac-harness camera board pad.png --calibration ...
#   - [0.707106781187, 0.0, 0.707106781187, -0.02]
#   - [0.0, -1.0, 0.0, 0.0]
#   - [0.707106781187, 0.0, -0.707106781187, 0.2]
#   - [0.0, 0.0, 0.0, 1.0]
#   entry_points: [[0.065, -0.02, 0.0], [0.05, -0.02, 0.0], [0.035, -0.02, 0.0], [0.02, -0.02, 0.0]]
#   positioning_height: 0.0169    # m, the tool tip's height with the needle's tip on the mark
#   handoff_height: 0.02
#   pull_height: 0.01
#   throws: 4
# ciac:
#   confidence: beta
#   lam_max: 0.8
#   beta_window: 30
#   L1: 100.0
#   L2: 2.0
#   lead: 0.05
#   frame_timeout: 0.1
# recognition:
#   model: harness/models/suture-expert.srm
#   ema_window: 10
#   threshold: 0.8
#   rate_hz: 20.0
