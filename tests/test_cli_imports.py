"""`ciac-harness` builds its parser without the heavy libraries, so `--help` starts at once.

Each check runs in a fresh interpreter: the test process itself has long imported torch
and pybullet through other tests.
"""
from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "pybullet", "cv2", "matplotlib", "scipy", "pandas", "distributed", "foxglove", "can")
#: the harness's simulations: emulators, the lock-step rig and runner, the tasks and their operators
SIMULATION = ("harness.emulators", "harness.emulate", "harness.rig", "harness.runner", "harness.suture",
              "harness.operators", "harness.scenarios", "harness.lockstep", "harness.reaching")

PARSE_EVERY_HELP = """
import contextlib, io, json, sys
import harness.cli
parser = harness.cli.build_parser()
commands = sorted(parser._subparsers._group_actions[0].choices)
codes = {}
for argv in [["--help"], *([name, "--help"] for name in commands)]:
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            parser.parse_args(argv)
        except SystemExit as done:
            codes[" ".join(argv)] = done.code
print(json.dumps({"commands": commands, "codes": codes, "modules": sorted(sys.modules)}))
"""


def _fresh(code: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stdout)


def test_building_the_parser_and_every_help_imports_no_heavy_library():
    seen = _fresh(PARSE_EVERY_HELP)
    assert {"run", "controller", "emulate", "bench", "bench-intent", "bench-recognition", "train", "study"} <= set(
        seen["commands"])
    assert set(seen["codes"].values()) == {0} and len(seen["codes"]) == len(seen["commands"]) + 1
    loaded = set(seen["modules"])
    assert sorted(m for m in loaded if m.split(".")[0] in HEAVY) == []
    assert sorted(m for m in loaded if m.startswith(SIMULATION)) == []


def test_help_of_the_cli_and_of_run_exit_0_with_their_usage():
    for argv, expected in ((["--help"], "usage: ciac-harness"), (["run", "--help"], "usage: ciac-harness run")):
        done = subprocess.run([sys.executable, "-m", "harness.cli", *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith(expected) and done.stderr == ""
    assert "--seed" in done.stdout and "--model" in done.stdout


def test_recognition_features_filters_and_grammar_load_without_torch():
    seen = _fresh("import json, sys\nimport controller.recognition.features, controller.recognition.filters, "
                  "controller.recognition.grammar\nprint(json.dumps({'modules': sorted(sys.modules)}))")
    assert "torch" not in seen["modules"]


def test_the_emulate_parser_offers_every_hand_of_the_emulator():
    from harness.cli import build_parser
    from harness.cli_defaults import FOXGLOVE_HAND
    from harness.emulate import HANDS

    emulate = build_parser()._subparsers._group_actions[0].choices["emulate"]
    hand = next(action for action in emulate._actions if action.dest == "hand")
    assert hand.choices == sorted([*HANDS, FOXGLOVE_HAND])
