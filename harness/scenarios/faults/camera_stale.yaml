# Under C-IAC with the endoscope: from 0.5 s frames reach the controller 400 ms after capture.
name: camera-stale
description: stale camera frames (400 ms old on arrival) -> lambda to its floor (human-only control)
base: target-reaching-camera
controller: ciac
duration: 1.8
fault:
  kind: camera_stale
  at: 0.5
  params: {delay: 0.4}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 1.15
  why: "as a dropped feed: no fresh frame arrives, so at most 34 frames at 30 Hz"
