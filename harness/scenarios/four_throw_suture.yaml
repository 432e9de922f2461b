# The paper's second user study (Sec. V-B): four consecutive throws across a wound line,
# bimanual. PSM1 (right hand, CHENA with the keydot) positions the needle at each entry
# point and pushes it along its arc to the exit point; PSM2 (left hand) takes the tip,
# pulls the needle out, pulls thread after the first two throws, and hands the needle back.
# Task frame: the ChArUco board (x along the wound, z out of the tissue). The endoscope
# looks at the phantom 45 degrees from the vertical from the +x side, so that the keydot,
# turned away from the shaft, faces it while the needle plane is perpendicular to the
# wound. Everything is on: camera at 30 Hz with the Beta confidence, 50 ms teleoperation
# delay, both arms at 1 kHz (a model file, `--model`, adds the classifier at 20 Hz).
name: four-throw-suture
description: Four throws across a wound, bimanual, with needle hand-off (paper Table III)
time_limit: 600.0
scene:
  camera_xyz: [0.16142136, 0.0, 0.14142136]   # 0.2 m from (0.02, 0, 0) along the view axis
  camera_rpy: [3.14159265, 0.78539816, 0.0]
links:
  sigma7: {delay: 0.050}      # the paper's teleoperation delay
  bus: {delay: 0.0}
  display_delay: 0.033        # one frame of a 30 Hz endoscope on the 2D display
controller:
  scale: 0.3
task:
  kind: four_throw_suture
  wound_x: [0.045, 0.030, 0.015, 0.000]
  wound_y: 0.0
  bite: 0.010
  needle: {radius: 0.012, grasp_from_back_deg: 30.0, centre_angle_deg: 225.0}
  protrusion_deg: 24.0
  pull_distance: 0.03
  thread_throws: 2
  thread_length: 0.05
  handoff_height: 0.02
  handoff_y: 0.0
  grasp_distance: 0.004
  start: [0.055, -0.005, 0.030]
  start_rotvec_deg: [0.0, -20.0, 20.0]
  psm2_start: [0.000, 0.030, 0.030]
ciac:
  confidence: beta
  beta_window: 30
  pull_height: 0.01
  turn_rate: 1.5      # rad/s: the alignment must follow the needle's turn in Push (up to ~1 rad/s by hand)
endoscope:
  enabled: true
  camera: {rate_hz: 30.0}
  width: 640
  height: 480
  latency: {delay: 0.033}
