"""Defaults and bounds that the command line's parsers show, kept apart from the modules
that use them: building the parser (`harness.cli.build_parser`) then imports no heavy
library (foxglove, pybullet, python-can), only this file and argparse.
"""
from __future__ import annotations

from pathlib import Path

#: the Foxglove WebSocket port of `--live` given without a port (harness.live)
DEFAULT_PORT = 8765
#: the bench files bundled with the harness, which `--bench NAME` finds by name
BENCH_DIR = Path(__file__).resolve().parent / "benches"
#: the bundled fault scenarios (harness.faults.spec), `ciac-harness faults --dir`'s default
FAULT_DIR = Path(__file__).parent / "scenarios" / "faults"
#: the bench whose ports `ciac-harness emulate` binds by default
EMULATED_BENCH = BENCH_DIR / "emulated.yaml"
#: s within which every master must send its first frame in a dry run
MASTER_DEADLINE = 2.0
#: the longest --duration (a week) and --master-deadline accepted
MAX_DURATION, MAX_MASTER_DEADLINE = 7 * 24 * 3600.0, 3600.0
#: both masters follow a Foxglove client (harness.foxglove_hand)
FOXGLOVE_HAND = "foxglove"
#: what `--cluster` takes, for every command that runs jobs (harness.jobs)
CLUSTER_HELP = ("run the jobs on a Dask cluster: a scheduler ADDRESS (tcp://HOST:PORT) or local[:N] "
                "(N worker processes on 127.0.0.1); needs the 'cluster' extra; overrides --jobs")


def timeline_beside(bench_file: Path) -> Path:
    """Where `emulate --scenario` writes its surgeme timeline by default and the dry run looks
    for it: beside the bench file, as NAME.timeline.json."""
    return bench_file.with_name(bench_file.stem + ".timeline.json")
