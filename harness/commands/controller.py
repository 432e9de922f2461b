"""`ciac-harness controller --bench FILE`: the production controller at 1 kHz against the devices
of a bench file, with the camera, recogniser and C-IAC its sections describe (the dry run,
`harness.dry_run`, imported when the command runs)."""
from __future__ import annotations

import argparse
from pathlib import Path

from harness.cli_defaults import DEFAULT_PORT, MASTER_DEADLINE


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("controller", help="run the production controller against the devices of a bench file")
    parser.add_argument("--bench", required=True, help="bench file (YAML), or a bundled one by name: emulated")
    parser.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    parser.add_argument("--master-deadline", type=float, default=MASTER_DEADLINE,
                        help=f"seconds within which every master must send its first frame (default {MASTER_DEADLINE:g})")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    parser.add_argument("--timeline", type=Path, default=None, metavar="FILE",
                        help="emulate's ground-truth surgeme timeline, to score the online accuracy against "
                             "(default: BENCH.timeline.json beside the bench file, if it is there)")
    parser.add_argument("--realtime", type=int, default=None, metavar="PRIORITY",
                        help="run the 1 kHz loop at SCHED_FIFO PRIORITY (2-99; Linux, root or CAP_SYS_NICE); "
                             "its worker threads at PRIORITY - 1")
    parser.add_argument("--live", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"stream what the controller sees to Foxglove on ws://127.0.0.1:PORT (default {DEFAULT_PORT})")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from harness.dry_run import main as dry_run

    return dry_run(args)
