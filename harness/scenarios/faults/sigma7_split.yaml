# One frame reaches the controller in two reads: 17 bytes on one tick, the rest on the next.
name: sigma7-split
description: a frame split across two reads -> reassembled, nothing refused or lost
base: target-reaching
duration: 0.8
fault:
  kind: sigma7_split
  at: 0.5
  params: {head: 17}
expect:
  any_of: [{intact: true}]
  bound: 0.002
  why: decoded whole in the poll that reads its second half, one tick later
