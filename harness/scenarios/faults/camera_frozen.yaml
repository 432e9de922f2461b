# Under C-IAC with the endoscope: from 0.5 s the feed repeats its last image with its old timestamp.
name: camera-frozen
description: frozen camera feed -> lambda to its floor (human-only control)
base: target-reaching-camera
controller: ciac
duration: 1.8
fault:
  kind: camera_feed
  at: 0.5
  params: {kind: freeze}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 1.15
  why: "at most 34 frames at 30 Hz: the next capture (33 ms), its latency (33 ms), then the Beta window of 30 frames after the 100 ms frame timeout"
