"""Report folders are replaced whole, never damaged: a run writes `<out>.partial` and it takes
the folder's place when the run ends; a run that raises or is killed leaves the previous
report byte for byte. A killed run's recording keeps its `/events` (and their Foxglove
`/log` lines) up to its last flushed chunk, and atomic files get the mode the umask gives."""
from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import matplotlib
import pytest
import yaml

from harness import atomic, cli
from harness.atomic import PARTIAL, atomic_folder, save_png, write_atomic
from harness.exit_status import BadInput
from harness.recording import RECORDING, Recorder, read_recording
from harness.scenarios import scenario_path

matplotlib.use("Agg")
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))


def _hashes(folder: Path) -> dict[str, str]:
    """Every file under `folder` (relative name) with the SHA-256 of its bytes."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _scenario_yaml(tmp_path: Path, name: str, time_limit: float, base: str = "target-reaching") -> Path:
    data = yaml.safe_load(scenario_path(base).read_text())
    data["time_limit"] = time_limit
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _siblings(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(out.name))


def _events(path: Path) -> list[dict]:
    return [payload for topic, _, payload in read_recording(path).messages if topic == "/events"]


def test_a_second_run_killed_mid_run_leaves_the_first_report_and_the_next_run_clears_its_leftovers(tmp_path):
    out = tmp_path / "report"
    short = str(_scenario_yaml(tmp_path, "short", 1.0))
    assert cli.main(["run", short, "--seed", "1", "--out", str(out)]) == 1  # not completed in 1 s: still a report
    before = _hashes(out)
    assert set(before) == {"result.json", "run.mcap", "summary.md", "trajectory.png"}
    assert json.loads((out / "result.json").read_text())["completed"] is False

    partial = out.with_name(out.name + PARTIAL) / RECORDING
    second = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", str(_scenario_yaml(tmp_path, "long", 60.0)),
                               "--seed", "2", "--out", str(out)], env=ENV, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE)
    try:
        flushed = 0.0  # s of recording the partial file holds whole
        while flushed < 1.0 and second.poll() is None:
            time.sleep(0.05)
            if partial.exists():
                messages = read_recording(partial).messages
                flushed = messages[-1][1] if messages else 0.0
    finally:
        second.kill()
        stderr = second.communicate()[1].decode()
    assert second.returncode == -signal.SIGKILL, stderr[-2000:]
    assert _hashes(out) == before  # the first report, byte for byte
    back = read_recording(partial)  # the killed run's recording: visibly partial, readable
    assert not back.complete and back.messages[-1][1] >= 1.0
    kinds = [e["kind"] for e in _events(partial)]
    assert kinds[0] == "run_start" and kinds.count("safety") >= 6 and "run_end" not in kinds
    assert _siblings(out) == ["report", "report.partial"]

    assert cli.main(["run", short, "--seed", "3", "--out", str(out)]) == 1
    assert _siblings(out) == ["report"]  # the stale partial folder cleared, the report replaced
    assert json.loads((out / "result.json").read_text())["seed"] == 3
    assert read_recording(out / RECORDING).complete
    assert [e["kind"] for e in _events(out / RECORDING)][-1] == "run_end"


class _Boom:
    """A tick hook that finds bad input at the first tick."""

    def before_tick(self, now, rig, hands):
        raise BadInput("scenario.yaml: task.start is out of reach (found at tick 1)")

    def after_tick(self, now, rig):
        pass


@pytest.mark.parametrize("base, runner", [("target-reaching", "harness.runner.run_scenario"),
                                          ("four-throw-suture", "harness.suture.runner.run_suture")])
def test_a_run_that_raises_at_tick_1_leaves_the_previous_report_byte_identical(tmp_path, monkeypatch, capsys,
                                                                               base, runner):
    out = tmp_path / "report"
    out.mkdir()
    (out / "result.json").write_text('{"seed": 1, "completed": true}')
    (out / RECORDING).write_bytes(b"\x89MCAP0\r\n the previous run's recording")
    (out / "summary.md").write_text("# the previous run\n")
    before = _hashes(out)
    module, name = runner.rsplit(".", 1)
    monkeypatch.setattr(runner, functools.partial(getattr(importlib.import_module(module), name), hooks=[_Boom()]))
    yaml_path = _scenario_yaml(tmp_path, "scenario", 5.0, base)
    assert cli.main(["run", str(yaml_path), "--seed", "2", "--out", str(out)]) == 2
    assert "task.start is out of reach" in capsys.readouterr().err
    assert _hashes(out) == before
    assert _siblings(out) == ["report"]  # no partial folder left behind


#: A run through the run command's folder handling, with a fault on PSM2 at 1.0 s and PSM1's
#: master going silent at 2.2 s; with "kill" it SIGKILLs itself at 2.5 s of simulated time.
EVENTFUL_RUN = r"""
import os, signal, sys
from pathlib import Path
from harness.atomic import atomic_folder
from harness.recording import RECORDING
from harness.runner import run_scenario
from harness.scenarios import load_scenario

class Faults:
    def before_tick(self, now, rig, hands):
        if now >= 1.0:
            rig.emulated_psms[2].faults.stop_heartbeat = True
        if now >= 2.2:
            rig.servers[1].stop_stream = True

    def after_tick(self, now, rig):
        if sys.argv[3] == "kill" and now >= 2.5:
            os.kill(os.getpid(), signal.SIGKILL)

with atomic_folder(sys.argv[2], RECORDING) as folder:
    run_scenario(load_scenario(sys.argv[1]), seed=4, out_dir=folder, hooks=[Faults()])
"""


def test_a_sigkilled_run_keeps_every_event_recorded_before_its_last_flushed_chunk(tmp_path):
    scenario = _scenario_yaml(tmp_path, "short", 2.5)
    done = {}
    for mode in ("kill", "whole"):
        done[mode] = subprocess.run([sys.executable, "-c", EVENTFUL_RUN, str(scenario), str(tmp_path / mode), mode],
                                    env=ENV, capture_output=True)
    assert done["kill"].returncode == -signal.SIGKILL, done["kill"].stderr.decode()[-2000:]
    assert done["whole"].returncode == 0, done["whole"].stderr.decode()[-2000:]
    assert not (tmp_path / "kill").exists()  # the killed run never took the folder's place
    killed = read_recording(tmp_path / f"kill{PARTIAL}" / RECORDING)
    whole = _events(tmp_path / "whole" / RECORDING)
    flushed = killed.messages[-1][1]
    assert not killed.complete and 2.0 <= flushed < 2.5  # chunks finish every 1 s of recording
    kept = [payload for topic, _, payload in killed.messages if topic == "/events"]
    assert kept == [e for e in whole if e["time"] <= flushed]  # the same events, every one up to the flush
    details = [e["detail"] for e in kept]
    assert kept[0]["kind"] == "run_start" and sum(d.startswith("ENABLED") for d in details) == 2
    assert any(d.startswith("FAULT") for d in details)  # PSM2's lost heartbeat, at 1.1 s
    late = [e for e in whole if e["time"] > flushed]
    assert any(e["detail"].startswith("HOLD") for e in late) and late[-1]["kind"] == "run_end"  # in the open chunk
    logs = [(t, p["level"], p["message"]) for topic, t, p in killed.messages if topic == "/log"]
    assert logs == [(e["time"], "ERROR" if e["detail"].startswith("FAULT") else "INFO", f"{e['kind']}: {e['detail']}")
                    for e in kept]  # the Foxglove log keeps every one of them too


@pytest.fixture
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077], indirect=True)
def test_atomic_files_and_recordings_get_the_mode_the_umask_gives(tmp_path, umask):
    import matplotlib.pyplot as plt

    write_atomic(tmp_path / "result.json", b"{}")
    save_png(plt.figure(), tmp_path / "figure.png")
    recorder = Recorder(tmp_path / RECORDING)
    recorder.close()
    with atomic_folder(tmp_path / "report", RECORDING) as folder:
        write_atomic(folder / "summary.md", b"#\n")
    for path in (tmp_path / "result.json", tmp_path / "figure.png", tmp_path / RECORDING,
                 tmp_path / "report" / "summary.md"):
        assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~umask), path.name
    assert oct((tmp_path / "report").stat().st_mode & 0o777) == oct(0o777 & ~umask)


def _report(folder: Path, **files: str) -> None:
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)


@pytest.mark.parametrize("exchange", [True, False])
def test_atomic_folder_replaces_a_report_whole_by_exchange_or_by_rename_aside(tmp_path, monkeypatch, exchange):
    out = tmp_path / "report"
    _report(out, **{RECORDING: "old", "trajectory.png": "old plot only the old run made"})
    if not exchange:  # as where renameat2 RENAME_EXCHANGE is unavailable
        monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
    with atomic_folder(out, RECORDING) as folder:
        assert folder == out.with_name("report.partial") and sorted(os.listdir(folder)) == []
        assert (out / RECORDING).read_text() == "old"  # untouched while the run goes on
        (folder / RECORDING).write_text("new")
    assert sorted(os.listdir(out)) == [RECORDING] and (out / RECORDING).read_text() == "new"
    assert _siblings(out) == ["report"]


def test_atomic_folder_refuses_a_folder_that_is_not_a_report_and_a_folder_being_written(tmp_path):
    notes = tmp_path / "notes"
    _report(notes, **{"thesis.tex": "months of work"})
    with pytest.raises(BadInput, match=f"without {RECORDING}"):
        with atomic_folder(notes, RECORDING):
            pass
    assert _hashes(notes) == {"thesis.tex": hashlib.sha256(b"months of work").hexdigest()}
    assert _siblings(notes) == ["notes"]
    out = tmp_path / "report"
    with atomic_folder(out, RECORDING) as folder:
        (folder / RECORDING).write_text("live")
        with pytest.raises(BadInput, match="another run is writing it"):
            with atomic_folder(out, RECORDING):
                pass
        assert (folder / RECORDING).read_text() == "live"  # the live run's folder is kept
    assert (out / RECORDING).read_text() == "live" and _siblings(out) == ["report"]
