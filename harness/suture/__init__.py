"""The paper's bimanual four-throw suture in simulation: phantom, needle, operator run, metrics."""
