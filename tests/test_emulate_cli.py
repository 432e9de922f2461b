"""The dry run as a person runs it: `ciac-harness emulate` in one process, `ciac-harness
controller --bench` in another, talking over loopback only.

Each command imports only what it runs (harness/commands/ is argparse plus imports on
call), so it runs in CI. `emulate` runs until it is interrupted (the Ctrl-C path) rather
than for a fixed --duration, because how long the controller takes to start is not
something a test may bet on.
"""
import json
import signal
import subprocess
import sys
import time

import yaml

CLI = [sys.executable, "-m", "harness.cli"]


def test_the_controller_dry_runs_against_emulate_in_another_process(tmp_path):
    ports_file, out = tmp_path / "bench.yaml", tmp_path / "out.json"
    emulate = subprocess.Popen([*CLI, "emulate", "--free-ports", "--ports-file", str(ports_file), "--duration", "120"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 90  # a safety net for a stuck start, not a timing check
        while not ports_file.exists():
            assert emulate.poll() is None and time.monotonic() < deadline, "emulate did not come up"
            time.sleep(0.1)
        bench = yaml.safe_load(ports_file.read_text())
        assert {m["host"] for m in bench["masters"].values()} == {"127.0.0.1"}
        assert {p["bus"]["host"] for p in bench["psms"].values()} == {"127.0.0.1"}
        controller = subprocess.run([*CLI, "controller", "--bench", str(ports_file), "--duration", "1.5",
                                     "--json", str(out)], capture_output=True, text=True, timeout=120)
        assert controller.returncode == 0, controller.stdout + controller.stderr
        assert "Got incomplete message" not in controller.stderr
    finally:
        emulate.send_signal(signal.SIGINT)
        served, _ = emulate.communicate(timeout=30)
    assert emulate.returncode == 0, served
    assert "interrupted" in served and "served" in served
    figures = json.loads(out.read_text())
    enabled = {(e["arm"], e["state"]) for e in figures["safety_events"]}
    assert {(1, "ENABLED"), (2, "ENABLED")} <= enabled
    for arm in figures["arms"].values():
        assert arm["master"]["accepted"] > 100 and arm["master"]["rejected"] == {}
        assert arm["psm"]["ticks_with_fresh_state"] > 50 and arm["psm"]["rejected"] == {}
        assert arm["psm"]["bus_errors"] == 0
    assert figures["ticks"] > 0 and figures["update_median_us"] > 0
