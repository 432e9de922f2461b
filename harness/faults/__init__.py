"""Fault injection on the lock-step rig and the fault matrix (`ciac-harness faults`).

Fault files live in harness/scenarios/faults/ (schema: `spec`); `kinds` (on `injector_base`) put each
fault in through the part it belongs to; `run.run_fault` runs one and returns its
`matrix.FaultRow`; `checker` judges the setpoints that really went on the wire.
See docs/faults.md.
"""
