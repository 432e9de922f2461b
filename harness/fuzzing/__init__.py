"""Fuzzing that the test suite (small budget) and `ciac-harness fuzz` (large budget) share.

The code lives in the installed package so that CI and the CLI run the very same
generators and invariants; only the budget differs. One module per concern:
`confidence` and `ciac_machine` (C-IAC's core), `sigma7` (the master stream decoder),
`bus` with its oracle `bus_reference` (the PSM joint-bus codec and client),
`controller_machine` (a hypothesis state machine over the whole production controller)
with its devices `controller_bed` and its invariants `setpoint_judge`. `budget` builds
the derandomized hypothesis settings they all use.
"""
