# Two frames reach the controller in one read (one held back and sent with the next).
name: sigma7-merge
description: two frames merged into one read -> both decoded, nothing refused or lost
base: target-reaching
duration: 0.8
fault: {kind: sigma7_merge, at: 0.5}
expect:
  any_of: [{intact: true}]
  bound: 0.002
  why: both decoded in the poll that reads them, one tick after the first was due
