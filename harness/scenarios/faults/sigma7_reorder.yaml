# Frame k is held back and written after frame k+1.
name: sigma7-reorder
description: reordered frames -> the late one rejected
base: target-reaching
duration: 0.8
fault: {kind: sigma7_reorder, at: 0.5}
expect:
  any_of: [{reject: old_sequence}]
  bound: 0.002
  why: the held frame arrives one tick later and is refused in that poll
