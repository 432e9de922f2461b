"""The paper's system at wall clock in two processes on loopback (issue 12, the first CI test).

`ciac-harness emulate --scenario four-throw-suture` serves the suture world, its novice
operator on both sigma.7 masters and the endoscope as MJPEG; `ciac-harness controller`
runs the production controller that the bench file describes (C-IAC with the Beta
confidence on the camera's markers, the online recogniser), each in its own process. The
test reads the controller's status line (once a second: lambda, the recogniser's surgeme)
and switches emulate's full occlusion on and off through its `/occlusion` endpoint.

Where the OS allows it (root or CAP_SYS_NICE), both run as a lab would run them: emulate
(the stand-in for the hardware, which has its own processors) at SCHED_FIFO 10, the
controller's 1 kHz loop at SCHED_FIFO 20 (`--realtime 20`; its workers at normal
priority). Elsewhere they run at normal priority, and a loaded machine may then fault an
arm by its watchdog.

Behaviour only: lambda rises while the markers are in view, falls to its floor under the
occlusion and rises again after it, the recogniser emits surgemes, both arms end ENABLED
with no FAULT. Every wait is on an event, with a generous deadline that is a safety net
for a stuck run, never a timing check (the machine running CI may be heavily loaded).
"""
from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest
import yaml

CLI = [sys.executable, "-m", "harness.cli"]
#: the status line's C-IAC part (harness.dry_run_task.TaskWatch.status)
STATUS = re.compile(r"lambda (?P<lam>[0-9.]+)\s+surgeme (?P<surgeme>\S+)")
#: a deadline for an event that should come within seconds: generous, for a loaded machine
EVENT_DEADLINE = 90.0
#: lambda counts as risen above this (the bench's lam_max is 0.8; its floor is 0)
RISEN = 0.3
EMULATE_PRIORITY, CONTROLLER_PRIORITY = 10, 20


def _may_run_realtime() -> bool:
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, *before)
        return True
    except (AttributeError, OSError):
        return False


REALTIME = _may_run_realtime()


def _emulate_realtime() -> None:  # in the child, before exec: every thread of emulate inherits it
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(EMULATE_PRIORITY))


class Lines:
    """A process's stdout lines, read in a thread; `until` waits for a matching one."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.all: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(process,), daemon=True)
        self._thread.start()

    def _read(self, process: subprocess.Popen) -> None:
        for line in process.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def until(self, predicate, what: str, deadline: float = EVENT_DEADLINE) -> re.Match:
        """The first status line after now whose C-IAC part satisfies `predicate`."""
        end = time.monotonic() + deadline
        while time.monotonic() < end:
            try:
                line = self._queue.get(timeout=1.0)
            except queue.Empty:
                continue
            if line is None:
                break
            self.all.append(line)
            match = STATUS.search(line)
            if match and predicate(float(match["lam"]), match["surgeme"], line):
                return match
        said = "".join([line for line in self.all if "->" in line or "further ones" in line][:20] + self.all[-5:])
        pytest.fail(f"no status line with {what} within {deadline:g} s; the controller printed:\n{said}")


def _occlude(bench: dict, mode: str) -> None:
    url = bench["camera"]["source"].replace("/stream.mjpg", "/occlusion")
    with urllib.request.urlopen(urllib.request.Request(url, data=mode.encode(), method="POST"), timeout=10) as reply:
        assert reply.status == 200


def _stop(process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        return process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()


@pytest.fixture
def emulated(tmp_path: Path):
    """emulate's suture in its own process; the bench file it wrote, read once it is there."""
    ports = tmp_path / "B.yaml"
    process = subprocess.Popen([*CLI, "emulate", "--scenario", "four-throw-suture", "--skill", "novice",
                                "--free-ports", "--ports-file", str(ports), "--duration", "600"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               preexec_fn=_emulate_realtime if REALTIME else None)
    try:
        end = time.monotonic() + EVENT_DEADLINE
        while not ports.exists():
            if process.poll() is not None or time.monotonic() > end:
                pytest.fail(f"emulate wrote no bench file: {process.stderr.read() if process.poll() is not None else ''}")
            time.sleep(0.2)
        yield ports, yaml.safe_load(ports.read_text())
    finally:
        _stop(process)


def test_lambda_follows_the_markers_through_a_full_occlusion_and_both_arms_end_enabled(emulated, tmp_path):
    ports, bench = emulated
    assert {"camera", "ciac", "recognition"} <= set(bench)
    out = tmp_path / "OUT.json"
    realtime = ["--realtime", str(CONTROLLER_PRIORITY)] if REALTIME else []
    controller = subprocess.Popen([*CLI, "controller", "--bench", str(ports), "--json", str(out), *realtime],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = Lines(controller)
        lines.until(lambda lam, *_: lam > RISEN, f"lambda above {RISEN} (the markers in view)")
        _occlude(bench, "full")
        lines.until(lambda lam, *_: lam == 0.0, "lambda at its floor 0 under the full occlusion")
        _occlude(bench, "off")
        lines.until(lambda lam, *_: lam > RISEN, f"lambda above {RISEN} again once the occlusion is off")
        lines.until(lambda _, surgeme, __: surgeme != "None", "a surgeme emitted by the recogniser")
        # a master stream that stalls for 30 ms holds an arm, which re-aligns and re-engages on
        # its own: stop on a line that shows both engaged, so the end state is not a moment of that
        lines.until(lambda _, __, line: "PSM1 ENABLED" in line and "PSM2 ENABLED" in line, "both arms ENABLED")
    finally:
        status = _stop(controller)
    figures = json.loads(out.read_text())
    assert status == 1  # stopped before the suture was done: the documented exit status
    assert figures["suture_done"] is False and figures["stopped_by"] is None
    assert {name: arm["supervisor"] for name, arm in figures["arms"].items()} == {"psm1": "ENABLED", "psm2": "ENABLED"}
    assert not [event for event in figures["safety_events"] if event["state"] == "FAULT"]
    assert figures["online_surgemes_seen"] and figures["recognition_steps"] > 0
    lam = figures["lambda"]
    assert lam["floor"] == 0.0 and 0.0 < lam["at_floor"] < 1.0 and lam["mean"] > 0.0
    assert figures["vision_frames_processed"] > 0 and figures["throw_sequence"] == "ciac"
