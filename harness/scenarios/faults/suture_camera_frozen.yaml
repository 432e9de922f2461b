# The four-throw suture under C-IAC, camera at 30 Hz: from 1.0 s the feed repeats its last
# image with its old timestamp.
name: suture-camera-frozen
description: frozen camera feed during the suture -> lambda to its floor (human-only control)
base: four-throw-suture
controller: ciac
duration: 2.5
fault:
  kind: camera_feed
  at: 1.0
  params: {kind: freeze}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 1.15
  why: "as camera-frozen: the next capture (33 ms), its latency (33 ms), then the Beta window of 30 frames after the 100 ms frame timeout"
