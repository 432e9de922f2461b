"""`ciac-harness study reaching|suture`: the paper's two user studies with simulated participants.

The parsers; the bodies (`harness.study.session`) are imported when a study runs. reaching
is Table II, suture Table III (7 novices, 1 intermediate, 1 expert, or `--quick`: 3
novices, one throw each). Exit status 1 if any run did not complete.
"""
from __future__ import annotations

import argparse

from harness.cli_defaults import CLUSTER_HELP
from harness.cli_types import model_file, non_negative_int, output_file, output_folder, positive_float, positive_int
from harness.study.sizes import FULL, QUICK


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("study", help="rerun a user study of the paper with simulated participants")
    which = parser.add_subparsers(dest="which", required=True)

    reaching = which.add_parser("reaching", help="the target-reaching study (Table II)")
    reaching.add_argument("--participants", type=positive_int, default=8)
    reaching.add_argument("--first-seed", type=non_negative_int, default=1)
    reaching.add_argument("--scenario", default="target-reaching")
    reaching.add_argument("--jobs", type=positive_int, default=1, help="parallel processes")
    reaching.add_argument("--cluster", help=CLUSTER_HELP)
    reaching.add_argument("--jobs-dir", type=output_folder, help="finished runs' results (default: <out>.jobs)")
    reaching.add_argument("--out", type=output_folder, default="reports/study-reaching", help="report folder")
    reaching.add_argument("--json", type=output_file, default=None, help="also write runs and summary here")
    reaching.set_defaults(func=main_reaching)

    suture = which.add_parser("suture", help="the four-throw suture study (Table III)")
    suture.add_argument("--novices", type=non_negative_int,
                        help=f"default {FULL['novices']} ({QUICK['novices']} with --quick)")
    suture.add_argument("--intermediates", type=non_negative_int, help=f"default {FULL['intermediates']} (0 with --quick)")
    suture.add_argument("--experts", type=non_negative_int, help=f"default {FULL['experts']} (0 with --quick)")
    suture.add_argument("--throws", type=positive_int, help="throws per suture (default: the scenario's; 1 with --quick)")
    suture.add_argument("--quick", action="store_true",
                        help="a small version: 3 novices, one throw each, at most 200 s simulated per suture")
    suture.add_argument("--first-seed", type=non_negative_int, default=1,
                        help="participants take consecutive seeds from here")
    suture.add_argument("--scenario", default="four-throw-suture")
    suture.add_argument("--time-limit", type=positive_float,
                        help="s of simulated time per suture (default: the scenario's; 200 with --quick)")
    suture.add_argument("--model", type=model_file, help="recogniser for C-IAC (.srm), trained on a non-participant")
    suture.add_argument("--jobs", type=positive_int, default=1, help="parallel processes")
    suture.add_argument("--cluster", help=CLUSTER_HELP)
    suture.add_argument("--jobs-dir", type=output_folder, help="finished runs' results (default: <out>.jobs)")
    suture.add_argument("--out", type=output_folder, default="reports/study-suture", help="report folder")
    suture.add_argument("--keep-runs", action="store_true", help="also keep each run's own folder under OUT/runs/")
    suture.add_argument("--json", type=output_file, default=None, help="also write runs and summary here")
    suture.set_defaults(func=main_suture)


def main_reaching(args: argparse.Namespace) -> int:
    from harness.study.session import main_reaching as reaching

    return reaching(args)


def main_suture(args: argparse.Namespace) -> int:
    from harness.study.session import main_suture as suture

    return suture(args)
