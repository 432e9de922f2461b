"""Every bad input to the CLI is one line on stderr naming the file, field or flag, exit 2, nothing written.

Each case runs `harness.cli.main` in-process from an empty working folder (so a default
`reports/...` would land in it too) and checks that the folder holds afterwards only the
inputs the case wrote: no report folder, no `--json` file. No case starts a run.
"""
from __future__ import annotations

import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from controller.recognition.model import MAGIC
from harness.cli import main
from harness.scenarios import scenario_path

REACHING = yaml.safe_load(scenario_path("target-reaching").read_text())
SUTURE = yaml.safe_load(scenario_path("four-throw-suture").read_text())


def scenario_with(tmp: Path, field: str, value: object, base: dict = REACHING) -> str:
    """A copy of the bundled target-reaching scenario with `field` (dotted) set to `value`."""
    data = yaml.safe_load(yaml.safe_dump(base))
    *parents, leaf = field.split(".")
    block = data
    for key in parents:
        block = block.setdefault(key, {})
    block[leaf] = value
    path = tmp / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def written(tmp: Path, name: str, content: bytes | str) -> str:
    path = tmp / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(path)


def fault_file(tmp: Path, **changes: object) -> str:
    """A folder with one fault file, the bundled link-latency one with `changes` made."""
    data = yaml.safe_load((scenario_path("target-reaching").parent / "faults" / "link_latency.yaml").read_text())
    data.update(changes)
    folder = tmp / "faults"
    folder.mkdir()
    (folder / "bad.yaml").write_text(yaml.safe_dump(data))
    return str(folder)


RUN = ["run", "--out", "out", "--json", "r.json"]
CASES: list[tuple[str, Callable[[Path], list[str]], str]] = [
    # the scenario file
    ("yaml syntax", lambda t: RUN + [written(t, "s.yaml", "name: [x\n")],
     "s.yaml: line 2, column 1: not valid YAML"),
    ("wrong type", lambda t: RUN + [scenario_with(t, "period", "fast")],
     "scenario.yaml: period: Input should be a valid number"),
    ("unknown key", lambda t: RUN + [scenario_with(t, "controler.scale", 0.3)],
     "scenario.yaml: controler: Extra inputs"),
    ("unknown nested key", lambda t: RUN + [scenario_with(t, "task.distance", [0.01])],
     "scenario.yaml: task.distance: Extra"),
    ("scalar file", lambda t: RUN + [written(t, "s.yaml", "target-reaching\n")],
     "s.yaml: expected a scenario: a mapping"),
    ("binary file", lambda t: RUN + [written(t, "s.yaml", bytes(range(200, 256)) * 4)],
     "s.yaml: not a UTF-8 text file"),
    ("empty file", lambda t: RUN + [written(t, "s.yaml", "")],
     "s.yaml: expected a scenario: a mapping of fields, got an empty"),
    ("directory as file", lambda t: RUN + [str(t)],
     "is a folder, expected a scenario YAML file"),
    ("missing file", lambda t: RUN + [str(t / "none.yaml")],
     "none.yaml: no such file"),
    ("unknown name", lambda t: RUN + ["target-reachin"],
     "no scenario 'target-reachin'"),
    ("nan distance", lambda t: RUN + [scenario_with(t, "task.distances", [0.015, float("nan")])],
     "scenario.yaml: task.distances.1: Input should be a finite number"),
    ("inf distance", lambda t: RUN + [scenario_with(t, "task.distances", [float("inf")])],
     "task.distances.0: Input should be a finite"),
    ("negative distance", lambda t: RUN + [scenario_with(t, "task.distances", [-0.015])],
     "task.distances.0: Input should be greater than or equal to 0"),
    ("nan link delay", lambda t: RUN + [scenario_with(t, "links.sigma7.delay", float("nan"))],
     "links.sigma7.delay: Input should be a finite"),
    ("inf camera pose", lambda t: RUN + [scenario_with(t, "scene.camera_xyz", [0.0, float("inf"), 0.1])],
     "scene.camera_xyz.1:"),
    ("nan operator", lambda t: RUN + [scenario_with(t, "operator.tremor_frequency", float("nan"))],
     "operator.tremor_frequency:"),
    ("zero watchdog", lambda t: RUN + [scenario_with(t, "controller.watchdog", 0.0)],
     "controller.watchdog: Input should be greater than 0"),
    ("loss above 1", lambda t: RUN + [scenario_with(t, "links.bus.loss", 1.5)],
     "links.bus.loss: Input should be less than or equal to 1"),
    ("nan cover",
     lambda t: RUN + [scenario_with(t, "endoscope.faults.occluders", [{"kind": "cover", "fraction": float("nan")}])],
     "endoscope.faults.occluders.0.fraction: Input should be a finite number"),
    ("nan ciac", lambda t: RUN + [scenario_with(t, "ciac.lam_max", float("nan"))],
     "ciac.lam_max:"),
    ("suture nan bite",
     lambda t: RUN + [scenario_with(t, "task.bite", float("nan"), SUTURE)],
     "task.bite: Input should be a finite number"),
    # flags
    ("negative seed", lambda t: RUN + ["--seed", "-1", "target-reaching"],
     "ciac-harness run: error: argument --seed: expected an integer >= 0, got '-1'"),
    ("seed not a number", lambda t: RUN + ["--seed", "one", "target-reaching"],
     "argument --seed: expected an integer >= 0"),
    ("out is a file", lambda t: ["run", "--out", written(t, "taken", "x"), "target-reaching"],
     "argument --out: "),
    ("out under a file", lambda t: ["run", "--out", str(Path(written(t, "taken", "x")) / "sub"), "target-reaching"],
     "argument --out: "),
    ("json in a file", lambda t: ["run", "--json", str(Path(written(t, "taken", "x")) / "r.json"), "target-reaching"],
     "argument --json: "),
    ("json in a missing folder", lambda t: ["run", "--json", str(t / "no" / "r.json"), "target-reaching"],
     "does not exist"),
    ("json is a folder", lambda t: ["run", "--json", str(t), "target-reaching"],
     "argument --json: "),
    ("missing model", lambda t: RUN + ["--model", str(t / "none.srm"), "four-throw-suture"],
     "argument --model: "),
    ("model is a folder", lambda t: RUN + ["--model", str(t), "four-throw-suture"],
     "argument --model: "),
    ("corrupt model", lambda t: RUN + ["--model", written(t, "m.srm", b"not a model at all"), "four-throw-suture"],
     "argument --model: "),
    ("truncated model",
     lambda t: RUN + ["--model", written(t, "m.srm", MAGIC + struct.pack("<I", 40) + b'{"form'),
                      "four-throw-suture"],
     "argument --model: "),
    ("throws 0", lambda t: RUN + ["--throws", "0", "four-throw-suture"],
     "argument --throws: expected an integer >= 1"),
    ("throws beyond the task", lambda t: RUN + ["--throws", "9", "four-throw-suture"],
     "--throws: throws must lie in 1..4"),
    ("suture flag on reaching", lambda t: RUN + ["--throws", "1", "target-reaching"],
     "--throws: only for suture scenarios"),
    ("jobs 0", lambda t: ["study", "reaching", "--jobs", "0", "--out", "out", "--json", "r.json"],
     "ciac-harness study reaching: error: argument --jobs"),
    ("participants 0", lambda t: ["study", "reaching", "--participants", "0", "--out", "out"],
     "argument --participants"),
    ("first seed -1", lambda t: ["study", "reaching", "--first-seed", "-1", "--out", "out"],
     "argument --first-seed"),
    ("study reaching on a suture", lambda t: ["study", "reaching", "--scenario", "four-throw-suture", "--out", "out"],
     "task.kind: expected target_reaching, got four_throw_suture"),
    ("study bad scenario",
     lambda t: ["study", "reaching", "--scenario", scenario_with(t, "period", -1), "--out", "out"],
     "scenario.yaml: period: Input should be greater than 0"),
    # these two were refused in one line before too (they come from the former test_study_cli)
    ("study no participants",
     lambda t: ["study", "suture", "--novices", "0", "--intermediates", "0", "--experts", "0",
                "--out", "out", "--json", "r.json"],
     "not all 0"),
    ("study corrupt model",
     lambda t: ["study", "suture", "--quick", "--model", written(t, "m.srm", b"x" * 64), "--out", "out"],
     "bad magic"),
    ("study throws 0", lambda t: ["study", "suture", "--quick", "--throws", "0", "--out", "out"],
     "argument --throws"),
    ("study time limit nan", lambda t: ["study", "suture", "--quick", "--time-limit", "nan", "--out", "out"],
     "argument --time-limit: expected a finite number > 0"),
    ("study missing model", lambda t: ["study", "suture", "--model", str(t / "model.srm"), "--out", "out"],
     "argument --model: "),
    ("study out is a file", lambda t: ["study", "suture", "--quick", "--out", written(t, "taken", "x")],
     "argument --out"),
    ("recordings 0", lambda t: ["dataset", "--operator", "expert", "--recordings", "0", "--out", "out"],
     "argument --recordings"),
    ("dataset time limit -1", lambda t: ["dataset", "--operator", "expert", "--time-limit", "-1", "--out", "out"],
     "argument --time-limit"),
    ("dataset on a reaching scenario",
     lambda t: ["dataset", "--operator", "expert", "--scenario", "target-reaching", "--out", "out"],
     "task.kind: expected four_throw_suture"),
    ("faults missing dir", lambda t: ["faults", "--dir", str(t / "none"), "--json", "r.json"],
     "argument --dir"),
    ("faults nan param",
     lambda t: ["faults", "--json", "r.json",
                "--dir", fault_file(t, fault={"kind": "link_latency", "at": 0.5, "params": {"delay": float("nan")}})],
     "bad.yaml: fault.params: delay: Input should be a finite number"),
    ("faults unknown kind",
     lambda t: ["faults", "--dir", fault_file(t, fault={"kind": "meteor", "at": 0.5}), "--json", "r.json"],
     "bad.yaml: fault: unknown fault kind 'meteor'"),
    ("faults unknown base", lambda t: ["faults", "--dir", fault_file(t, base="nowhere"), "--json", "r.json"],
     "bad.yaml: base: no scenario 'nowhere'"),
    ("faults unknown name", lambda t: ["faults", "--only", "nope", "--json", "r.json"],
     "--only: no fault scenario named nope"),
    ("bench floor ticks -1", lambda t: ["bench", "--floor-ticks", "-1", "--json", "r.json"],
     "argument --floor-ticks"),
    ("bench time limit 0", lambda t: ["bench", "--scenario", "four-throw-suture", "--time-limit", "0", "--json", "r.json"],
     "argument --time-limit"),
    ("bench unknown scenario", lambda t: ["bench", "--scenario", "nowhere", "--json", "r.json"], "nowhere"),
    ("vision poses 0", lambda t: ["vision-accuracy", "--poses", "0", "--json", "r.json"],
     "argument --poses"),
    ("vision calibration 2", lambda t: ["vision-accuracy", "--calibration-poses", "2", "--json", "r.json"],
     "argument --calibration-poses: expected an integer >= 3"),
    ("vision fraction 1.5", lambda t: ["vision-occlusion", "--fractions", "0", "1.5", "--json", "r.json"],
     "argument --fractions"),
    ("vision frames 0", lambda t: ["vision-bench", "--frames", "0", "--json", "r.json"],
     "argument --frames"),
    ("fuzz examples 0", lambda t: ["fuzz", "confidence", "--examples", "0"],
     "argument --examples"),
    ("fuzz seed -1", lambda t: ["fuzz", "sigma7", "--seed", "-1"],
     "argument --seed"),
    ("intent delay inf", lambda t: ["bench-intent", "--delay", "inf", "--json", "r.json"],
     "argument --delay"),
    ("intent repeats 0", lambda t: ["bench-intent", "--repeats", "0", "--json", "r.json"],
     "argument --repeats"),
    ("unknown flag", lambda t: ["run", "--sed", "1", "target-reaching"],
     "unrecognized arguments: --sed"),
]


@pytest.mark.parametrize("argv, names", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(argv, names, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = argv(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert names in err and "Traceback" not in err
    assert sorted(tmp_path.rglob("*")) == before  # no report folder, no --json file, no reports/


def test_the_installed_command_prints_only_the_error_line(tmp_path):
    """Through a real process: no import banner (pybullet's build time) beside the line."""
    done = subprocess.run([sys.executable, "-m", "harness.cli", "run", "target-reaching", "--seed", "-1"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == "ciac-harness run: error: argument --seed: expected an integer >= 0, got '-1'\n"
    assert list(tmp_path.iterdir()) == []
