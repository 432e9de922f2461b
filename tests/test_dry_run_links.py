"""The dry run's links: what the services refuse, and what the controller does when its
devices say nothing or go away (issue 15). Real TCP on loopback, real python-can clients,
the production controller; every wait has a transport deadline that is never asserted.
"""
import contextlib
import json
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml

from controller.bench import dump_bench
from controller.controller import Controller
from firmware_io.clock import MonotonicClock
from firmware_io.sigma7 import Sigma7Client
from harness.cli import main as cli_main
from harness.cli_defaults import EMULATED_BENCH as BUNDLED_BENCH
from harness.dry_run import LOST_AFTER, DryRun
from harness.emulate import PERIOD, EmulatedDvrk, EmulatePorts, Pacer
from harness.emulators.latency import LinkImpairment
from harness.emulators.sigma7 import RealtimeSigma7Service
from harness.emulators.socketcand_server import Limits
from harness.lockstep.rig import hand_state
from test_sigma7_link import stepped

CLI = [sys.executable, "-m", "harness.cli"]


def _until(condition, seconds=10.0):
    """Wait for `condition()`; False if the transport deadline passed first."""
    end = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


def _closed_by_peer(sock, seconds=5.0):
    """True once the peer closed `sock` (EOF or reset) with no byte sent before."""
    sock.settimeout(seconds)
    try:
        return sock.recv(1) == b""
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def _streams(client, frames):
    """Poll `client` until it has accepted `frames` more states (False at the transport deadline)."""
    goal = client.decoder.accepted + frames
    return _until(lambda: client.poll() is not None and client.decoder.accepted >= goal)


def test_a_second_connection_to_a_master_is_refused_and_counted_while_the_first_keeps_its_stream():
    state = hand_state(np.zeros(3), np.zeros(3))
    service = RealtimeSigma7Service(lambda now: state, impairment=LinkImpairment(delay=0.0))
    with stepped(service) as (host, port):
        first = Sigma7Client(host, port, MonotonicClock())
        first.connect()
        try:
            assert _streams(first, 20)
            second = socket.create_connection((host, port), timeout=2.0)
            assert _closed_by_peer(second)
            second.close()
            assert service.server.refused == 1
            assert _streams(first, 50)
            assert first.connected and not first.decoder.rejected
            first.close()  # the controller leaves: the next one is served, not refused
            again = Sigma7Client(host, port, MonotonicClock())
            again.connect()
            assert _streams(again, 20)
            again.close()
            assert service.server.refused == 1
        finally:
            first.close()


def test_controller_wide_overruns_are_reported_under_the_controllers_name():
    said = []
    run = DryRun(Controller([]), MonotonicClock(), period=0.005, say=said.append)  # 5 ms: beyond twice 1 ms
    run.tick(0.0)
    assert said == ["    0.000 s  controller overrun: tick 5.00 ms after the last (limit 2.00 ms) (further ones counted)"]
    assert run.figures()["controller_events"] == {"controller overrun": 1}


@pytest.mark.parametrize("argv, message", [
    (["controller", "--bench", "emulated", "--duration", "nan"], "--duration: expected seconds in (0, 604800], got nan"),
    (["controller", "--bench", "emulated", "--duration", "0"], "--duration: expected seconds in (0, 604800], got 0.0"),
    (["controller", "--bench", "emulated", "--master-deadline", "inf"], "--master-deadline: expected seconds in (0, 3600]"),
    (["controller", "--bench", "emulated", "--master-deadline", "-2"], "--master-deadline: expected seconds in (0, 3600]"),
    (["emulate", "--duration", "-1"], "--duration: expected seconds in (0, 604800], got -1.0"),
    (["emulate", "--seed", "-3"], "--seed: expected an integer from 0 to 2147483647, got -3"),
])
def test_bad_flags_exit_2_with_one_line_naming_the_flag(argv, message, capsys):
    assert cli_main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("error: ") and captured.err.count("\n") == 1 and message in captured.err
    assert captured.out == ""


def test_a_bad_bench_file_is_one_line_on_stderr_naming_file_and_field(tmp_path, capsys):
    bench = tmp_path / "bench.yaml"
    data = yaml.safe_load(BUNDLED_BENCH.read_text())
    data["masters"]["right"]["watchdog"] = float("nan")
    bench.write_text(yaml.safe_dump(data))
    assert cli_main(["controller", "--bench", str(bench)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith(f"error: {bench}: masters.right.watchdog: ")


@pytest.fixture
def served_dvrk():
    """The emulated dVRK on free ports, paced at 1 kHz in a thread of this process."""
    dvrk = EmulatedDvrk(EmulatePorts(), hand="still")
    bench = dvrk.start()
    stop = threading.Event()
    service = threading.Thread(target=Pacer(dvrk.clock).run, args=(dvrk.step,), kwargs={"stop": stop})
    service.start()
    yield dvrk, bench
    stop.set()
    service.join()
    dvrk.close()


def test_a_controller_whose_masters_are_held_by_silent_clients_exits_3_naming_them(served_dvrk, tmp_path, capfd):
    """Silent local clients take both master ports first; the controller is refused there, so
    it hears no master frame and stops at its --master-deadline with one line that says so."""
    dvrk, bench = served_dvrk
    squatters = [socket.create_connection(s.server.address, timeout=2.0) for s in dvrk.masters.values()]
    assert _until(lambda: all(s.server.client_connected for s in dvrk.masters.values()))
    bench_file, out = tmp_path / "bench.yaml", tmp_path / "out.json"
    bench_file.write_text(dump_bench(bench, "test"))
    code = cli_main(["controller", "--bench", str(bench_file), "--master-deadline", "0.5", "--duration", "30",
                     "--json", str(out)])
    captured = capfd.readouterr()
    assert code == 3, captured.out + captured.err
    lines = [line for line in captured.out.splitlines() if "no master frames for 0.5 s" in line]
    right, left = (f"{m.host}:{m.port}" for m in (bench.masters["right"], bench.masters["left"]))
    assert lines == [f"the control loop stopped: no master frames for 0.5 s from master_right (sigma7-tcp {right}), "
                     f"master_left (sigma7-tcp {left})"]
    figures = json.loads(out.read_text())
    assert figures["lost"] == ["master_right", "master_left"]
    assert figures["arms"]["psm1"]["master"]["accepted"] == figures["arms"]["psm2"]["master"]["accepted"] == 0
    assert [s.server.refused for s in dvrk.masters.values()] == [1, 1]
    assert "Traceback" not in captured.out + captured.err
    for sock in squatters:
        sock.close()


@contextlib.contextmanager
def emulate_process(tmp_path):
    """`ciac-harness emulate` on free ports in another process; yields it and its bench file.
    On the way out it is interrupted (if still alive) and its output kept in `.served`."""
    ports_file = tmp_path / "bench.yaml"
    emulate = subprocess.Popen([*CLI, "emulate", "--free-ports", "--ports-file", str(ports_file), "--duration", "120"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert _until(ports_file.exists, 90) and emulate.poll() is None, "emulate did not come up"
        yield emulate, ports_file
    finally:
        if emulate.poll() is None:
            emulate.send_signal(signal.SIGINT)
        try:
            emulate.served, _ = emulate.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            emulate.kill()
            emulate.served, _ = emulate.communicate()


def controller_until_engaged(ports_file, out, duration):
    """`ciac-harness controller` on `ports_file`; returns it and its output up to both arms ENABLED."""
    controller = subprocess.Popen([*CLI, "controller", "--bench", str(ports_file), "--duration", str(duration),
                                   "--json", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    while sum("-> ENABLED" in line for line in seen) < 2:
        line = controller.stdout.readline()
        if not line:
            controller.kill()
            raise AssertionError("the controller ended before both arms engaged:\n" + "".join(seen))
        seen.append(line)
    return controller, "".join(seen)


def open_raw_session(address, channel):
    """A client that opens `channel` in raw mode and then never reads or sends again; returns
    it and the server's replies up to the second < ok > (or until the server closed it)."""
    sock = socket.create_connection(address, timeout=5.0)
    sock.sendall(f"< open {channel} >< rawmode >".encode())
    reply = b""
    while reply.count(b"< ok >") < 2 and (chunk := sock.recv(256)):
        reply += chunk
    return sock, reply


@pytest.mark.slow  # wall-clock 1 kHz in two processes: other load on a 2-core machine trips the PSM watchdog
def test_fifty_idle_bus_sessions_leave_both_arms_enabled(tmp_path):
    """Once the controller has both arms, 50 more loopback clients open the PSM channels and then
    never read or send: the 5th and later sessions of a channel get socketcand's error line,
    and the PSMs keep their 1 kHz loop (no heartbeat loss, no FAULT)."""
    out = tmp_path / "out.json"
    per_channel = Limits().per_channel
    replies, idle = [], []
    try:
        with emulate_process(tmp_path) as (emulate, ports_file):
            address = tuple(yaml.safe_load(ports_file.read_text())["psms"]["psm1"]["bus"][k] for k in ("host", "port"))
            controller, seen = controller_until_engaged(ports_file, out, duration=5)
            for n in range(50):
                channel = f"psm{n % 2 + 1}"
                sock, reply = open_raw_session(address, channel)
                idle.append(sock)
                replies.append((channel, reply))
            rest, err = controller.communicate(timeout=60)
    finally:
        for sock in idle:
            sock.close()
    assert controller.returncode == 0, seen + rest + err
    figures = json.loads(out.read_text())
    assert [arm["supervisor"] for arm in figures["arms"].values()] == ["ENABLED", "ENABLED"]
    assert not [e for e in figures["safety_events"] if e["state"] == "FAULT"]
    for channel in ("psm1", "psm2"):  # the controller holds one session of each
        got = [reply for name, reply in replies if name == channel]
        assert all(reply.startswith(b"< hi >< ok >< ok >") for reply in got[:per_channel - 1])
        refusal = f"< hi >< error could not open bus {channel}: it has {per_channel} sessions, the limit >".encode()
        assert got[per_channel - 1:] == [refusal] * (25 - per_channel + 1)
    served = [line for line in emulate.served.splitlines() if line.startswith("served ")]
    assert len(served) == 1 and served[0].endswith(f"refused {50 - 2 * (per_channel - 1)} socketcand (session_limit)")


def test_a_controller_whose_emulate_is_killed_exits_3_naming_the_lost_devices(tmp_path):
    """Both processes as a person runs them; emulate is SIGKILLed once both arms are engaged."""
    out = tmp_path / "out.json"
    with emulate_process(tmp_path) as (emulate, ports_file):
        controller, seen = controller_until_engaged(ports_file, out, duration=60)
        emulate.send_signal(signal.SIGKILL)
        try:
            rest, err = controller.communicate(timeout=60)
        finally:
            controller.kill()
    text = seen + rest
    assert controller.returncode == 3, text + err
    figures = json.loads(out.read_text())
    lost = set(figures["lost"])
    pairs = [{"master_right", "psm1"}, {"master_left", "psm2"}]
    assert any(pair <= lost for pair in pairs) and lost <= set().union(*pairs)
    for (name, arm), pair in zip(figures["arms"].items(), pairs):
        assert (arm["psm"]["robot_state"] == "lost") == (name in lost)
        if pair <= lost:  # stopped about a second of its own ticks after its links went (a late
            # tick's catch-up on a loaded machine adds ticks, hence the half-second margin)
            assert 1 <= arm["quiet_ticks"] <= 1.5 * LOST_AFTER / PERIOD
    assert figures["stopped_by"].startswith("every link of PSM")
    assert [line for line in text.splitlines() if "the control loop stopped" in line] == [
        f"the control loop stopped: {figures['stopped_by']}"]
    assert "Traceback" not in text and "Traceback" not in err
    assert all(line.startswith(("python-can ", "pybullet build time")) for line in err.splitlines()), err
