# Under C-IAC with the endoscope: from 0.5 s no frame arrives at all.
name: camera-dropped
description: dropped camera frames -> lambda to its floor (human-only control)
base: target-reaching-camera
controller: ciac
duration: 1.8
fault:
  kind: camera_feed
  at: 0.5
  params: {kind: drop}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 1.15
  why: "at most 34 frames at 30 Hz: the last frame's latency, the 100 ms frame timeout, then one miss a frame period for the 30-frame window"
