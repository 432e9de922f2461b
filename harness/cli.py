"""`ciac-harness`: one entry point, one module per subcommand under `harness.commands`.

Each module there exposes `register(subparsers)`, which adds its parser and sets
`func(args) -> int` as the default. Discovery keeps this file free of an if-ladder.
A command module is argparse only: `register` uses light helpers (`harness.cli_types`,
`harness.cli_defaults`, `harness.exit_status`) and `func` imports the library code it runs
when it is called, so building the parser loads no torch, pybullet, OpenCV or scipy and
`ciac-harness --help` starts at once (tests/test_cli_imports.py holds it).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import NoReturn

from harness import commands
from harness.exit_status import BadInput, ExitStatus


class OneLineParser(argparse.ArgumentParser):
    """A parser whose error is one line (`ciac-harness run: error: argument --seed: ...`)
    and exit status 2, without the usage block; its sub-parsers are of the same class."""

    def error(self, message: str) -> NoReturn:
        self.exit(ExitStatus.BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="ciac-harness",
        description="C-IAC shared-control teleoperation on an emulated dVRK: run, bench, train, study.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, or a bad flag already reported in one line
        return int(done.code or 0)
    try:
        return int(args.func(args) or 0)
    except BadInput as error:
        print(f"error: {error}", file=sys.stderr)
        return ExitStatus.BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
