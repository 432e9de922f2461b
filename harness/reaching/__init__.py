"""The paper's first study, target reaching, as a lock-step task: schema, operator, experimenter, metrics, report."""
