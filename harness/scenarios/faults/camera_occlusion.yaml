# Under C-IAC with the endoscope: from 0.5 s an occlusion burst hides both markers (a
# tissue flap over the ChArUco board, an instrument in front of the keydot).
name: camera-occlusion
description: occlusion burst (board and keydot covered) -> lambda to its floor (human-only control)
base: target-reaching-camera
controller: ciac
duration: 1.8
fault:
  kind: camera_feed
  at: 0.5
  params: {kind: cover, targets: [board, keydot], fraction: 1.0}
expect:
  any_of: [{lambda_at_most: 0.0}]
  bound: 1.15
  why: "every frame from the next capture on is a miss: the 30-frame window, plus capture and latency"
