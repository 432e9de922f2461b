"""How many participants, throws and seconds a suture study runs: the full study of the paper
or `--quick`, with each flag given overriding either. Apart from the study's code so that
the parser shows the defaults without importing it."""
from __future__ import annotations

import argparse

QUICK = {"novices": 3, "intermediates": 0, "experts": 0, "throws": 1, "time_limit": 200.0}
FULL = {"novices": 7, "intermediates": 1, "experts": 1, "throws": None, "time_limit": None}


def study_size(args: argparse.Namespace) -> dict[str, int | float | None]:
    """The counts, throws and time limit of `study suture`'s flags (None: the scenario's)."""
    base = QUICK if args.quick else FULL
    return {k: base[k] if getattr(args, k) is None else getattr(args, k) for k in base}
