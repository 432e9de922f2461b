"""The paper's two user studies rerun with simulated participants.

`reaching` and `suture` run the participants (in parallel processes through `jobs`),
`statistics` turns their runs into the paper's figures and tests, `tables` writes
Tables II and III as Markdown beside the paper's numbers (`paper`), `figures` draws
the report's plots and `report` writes the report folder atomically.
"""
