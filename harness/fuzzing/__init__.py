"""Fuzzing that the test suite (small budget) and `ciac-harness fuzz` (large budget) share.

The code lives in the installed package so that CI and the CLI run the very same
generators and invariants; only the budget differs. One module per target:
`confidence` and `ciac_machine` (C-IAC's core), `sigma7` (the master stream decoder),
`bus` (the PSM joint-bus decoder and client), `controller_machine` (a hypothesis state
machine over the whole production controller on its real links). `budget` builds the
derandomized hypothesis settings they all use.
"""
