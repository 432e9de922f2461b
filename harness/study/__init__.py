"""The paper's two user studies rerun with simulated participants.

`reaching` and `suture` run the participants (as `harness.jobs` jobs, described in
`jobs`: in this process, a process pool or on a Dask cluster), `statistics` turns their
runs into the paper's figures and tests, `effects` adds effect sizes with bootstrap
intervals, `power` the participants each effect needs, `tables` writes Tables II and III
as Markdown beside the paper's numbers (`paper`), `figures` draws the report's plots and
`report` writes the report folder atomically. `session` holds the bodies of `ciac-harness study`,
`sizes` the participant counts of the full study and of `--quick`.
"""
