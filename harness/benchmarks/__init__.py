"""Benchmarks: how fast the harness and the controller's parts run, and whether the intent
estimate beats the delayed master. `lockstep` times a whole target-reaching run and
`speed_floor` the real parts under it, `intent` the IAC estimate and the C-IAC blender,
`recognition` the surgeme classifier online and in training. Their figures are printed by
the CLI (`ciac-harness bench`, `bench-intent`, `bench-recognition`), never compared with a
threshold of time.
"""
