"""`run --live`: a real WebSocket client, speaking the foxglove-sdk server's subprotocol,
connects to a running run, subscribes to every channel it advertises and receives messages
on each, stamped with the run's simulated time; the server listens on 127.0.0.1 only."""
from __future__ import annotations

import asyncio
import json
import os
import re
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import websockets
import yaml

from harness import cli
from harness.scenarios import scenario_path

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
SUBPROTOCOL = "foxglove.sdk.v1"  # what the 0.30 server speaks (it refuses foxglove.websocket.v1)
MESSAGE_DATA, TIME = 0x01, 0x02  # binary opcodes of the server
#: what a C-IAC target-reaching run with the endoscope streams (the controller's tracker gives the vision and annotation topics)
TOPICS = {"/tf", "/endoscope/image", "/endoscope/annotations", "/scene", "/log", "/events", "/endoscope/truth",
          "/vision/psm1", "/ciac/psm1", "/operator/hand", "/master_right/state"} | {
    f"/psm{arm}/{name}" for arm in (1, 2) for name in ("tool_world_truth", "true_js", "measured_js", "setpoint_js",
                                                       "supervisor")}


def _listening(port: int) -> list[str]:
    """The addresses a socket listens on `port` at (the kernel's TCP tables)."""
    found = []
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        for row in Path(table).read_text().splitlines()[1:]:
            local, state = row.split()[1], row.split()[3]
            address, hex_port = local.split(":")
            if int(hex_port, 16) == port and state == "0A":  # LISTEN
                raw = bytes.fromhex(address)
                raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))  # per 32-bit word, little-endian
                found.append(socket.inet_ntop(family, raw))
    return found


async def _subscribe(ws, ids: list[int]) -> None:
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": i} for i in ids]}))


async def _answer_text(ws, message: dict, channels: dict) -> None:
    """Subscribe to every newly advertised channel, and again to one the server did not know yet
    (the 0.30 server can take a subscription for a channel it has just advertised before it
    knows the channel itself)."""
    if message["op"] == "advertise":
        new = [c["id"] for c in message["channels"] if c["id"] not in channels]
        channels.update({c["id"]: c for c in message["channels"]})
        await _subscribe(ws, new)
    elif message["op"] == "status" and (unknown := re.fullmatch(r"Unknown channel ID: (\d+)", message["message"])):
        await asyncio.sleep(0.05)
        await _subscribe(ws, [int(unknown.group(1))])


async def _watch(url: str, deadline: float,
                 expected: set[str] = TOPICS) -> tuple[dict[int, dict], dict[int, list[int]], list[int]]:
    """Subscribe to every channel as it is advertised; return channels, log times per channel
    and the server times, once every expected topic and every advertised one has a message,
    or at `deadline`."""
    channels: dict[int, dict] = {}
    received: dict[int, list[int]] = {}
    times: list[int] = []
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        while time.monotonic() < deadline:
            got = {channels[c]["topic"] for c in received}
            if got >= expected and got == {channels[c]["topic"] for c in channels} and len(times) > 1:
                break
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.1, deadline - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(raw, str):
                await _answer_text(ws, json.loads(raw), channels)
            elif raw[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", raw, 1)
                received.setdefault(subscription, []).append(log_time)
            elif raw[0] == TIME:
                times.append(struct.unpack_from("<Q", raw, 1)[0])
    return channels, received, times


def test_a_websocket_client_subscribes_to_every_channel_of_a_live_run_and_receives_each(tmp_path):
    data = yaml.safe_load(scenario_path("target-reaching-camera").read_text())
    data["time_limit"] = 40.0  # longer than the test watches: the run is stopped once it has seen enough
    scenario = tmp_path / "long.yaml"
    scenario.write_text(yaml.safe_dump(data))
    run = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", str(scenario), "--controller", "ciac",
                            "--live", "0", "--out", str(tmp_path / "report")], env=ENV, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        line = run.stdout.readline()
        match = re.match(r"live view: ws://127\.0\.0\.1:(\d+) ", line)
        assert match, line + run.stderr.read()[-2000:]
        port = int(match.group(1))
        channels, received, times = asyncio.run(_watch(f"ws://127.0.0.1:{port}", time.monotonic() + 60.0))
        assert _listening(port) == ["127.0.0.1"]  # loopback only
        assert run.poll() is None  # still running: everything came while it ran
    finally:
        run.kill()
        run.communicate()
    topics = {c["topic"]: c for c in channels.values()}
    assert set(topics) == TOPICS
    assert {channels[c]["topic"] for c in received} == TOPICS  # a message on every channel
    assert topics["/endoscope/image"]["schemaName"] == "foxglove.CompressedImage"
    assert topics["/tf"]["encoding"] == "protobuf" and topics["/psm1/supervisor"]["schemaName"] == "ciac.SupervisorState"
    tf = received[topics["/tf"]["id"]]
    assert all(0 < t < 40e9 for t in tf) and tf == sorted(tf)  # simulated time, in order
    assert times == sorted(times) and times[-1] < 40e9


def test_a_live_port_out_of_range_is_refused_in_one_line(tmp_path, capsys):
    assert cli.main(["run", "target-reaching", "--live", "70000", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err == "error: --live: expected a port in 0..65535, got 70000\n"
    assert list(tmp_path.iterdir()) == []


EMULATE_TOPICS = {"/tf", "/psm1/true_js", "/psm2/true_js", "/psm1/state", "/psm2/state", "/master_right/hand",
                  "/master_left/hand"}
CLIENT_MESSAGE = 0x01  # the client's binary opcode for a message on a channel it advertised


async def _drive(url: str, deadline: float) -> tuple[set[str], list[tuple[float, dict]]]:
    """Subscribe to everything; once each channel has a message, advertise the Teleop panel's
    Twist topic, publish linear x = 1 for 1 s, then nothing; return the topics that had
    messages and the right hand's samples with the wall time they arrived (s from the push)."""
    channels: dict[int, dict] = {}
    got: set[str] = set()
    hand: list[tuple[float, dict]] = []
    pushed_at = None
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        while time.monotonic() < deadline:
            now = time.monotonic()
            if pushed_at is None and got >= EMULATE_TOPICS:
                await ws.send(json.dumps({"op": "advertise", "channels": [
                    {"id": 7, "topic": "/master_right/cmd_vel", "encoding": "json", "schemaName": "geometry_msgs/Twist"}]}))
                pushed_at = now
            if pushed_at is not None and now - pushed_at < 1.0:
                twist = {"linear": {"x": 1.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
                await ws.send(struct.pack("<BI", CLIENT_MESSAGE, 7) + json.dumps(twist).encode())
            if pushed_at is not None and now - pushed_at > 2.5:
                break
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(raw, str):
                await _answer_text(ws, json.loads(raw), channels)
            elif raw[0] == MESSAGE_DATA:
                subscription = struct.unpack_from("<I", raw, 1)[0]
                topic = channels[subscription]["topic"]
                got.add(topic)
                if topic == "/master_right/hand" and pushed_at is not None:
                    hand.append((time.monotonic() - pushed_at, json.loads(raw[13:])))
    return got, hand


def test_emulate_live_streams_the_arms_and_the_foxglove_hand_follows_a_published_twist(tmp_path):
    emulate = subprocess.Popen([sys.executable, "-m", "harness.cli", "emulate", "--free-ports", "--hand", "foxglove",
                                "--live", "0", "--duration", "60"], env=ENV, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        line = emulate.stdout.readline()
        match = re.match(r"live view: ws://127\.0\.0\.1:(\d+) ", line)
        assert match, line + emulate.stderr.read()[-2000:]
        got, hand = asyncio.run(_drive(f"ws://127.0.0.1:{match.group(1)}", time.monotonic() + 40.0))
        assert _listening(int(match.group(1))) == ["127.0.0.1"]
    finally:
        emulate.terminate()
        emulate.communicate()
    assert got == EMULATE_TOPICS  # a message on every channel
    during = [p for t, p in hand if 0.3 < t < 1.0]
    after = [p for t, p in hand if t > 2.0]
    assert during and after
    x0 = hand[0][1]["position"][0]
    assert all(p["presence"] for p in during) and not any(p["presence"] for p in after)  # released 0.5 s after
    final = np.array(after[-1]["position"])
    # 0.02 m/s along x for the 1 s of messages and the 0.5 s the last one holds until the
    # hand counts as released (the messages' latency on a loaded machine blurs the ends)
    assert final[0] - x0 == pytest.approx(0.03, abs=0.006) and np.abs(final[1:]).max() < 1e-9
    assert after[0]["position"] == after[-1]["position"]  # still once released


def test_the_foxglove_hand_needs_the_live_view(capsys):
    assert cli.main(["emulate", "--free-ports", "--hand", "foxglove", "--duration", "1"]) == 2
    assert capsys.readouterr().err == "error: --hand foxglove: the hand follows a Foxglove client, give --live [PORT] too\n"


CONTROLLER_TOPICS = {"/tf", "/events", "/log"} | {f"/psm{arm}/{name}" for arm in (1, 2)
                                                   for name in ("supervisor", "measured_js")} | {
    "/master_psm1/state", "/master_psm2/state"}


@pytest.mark.slow  # two processes to start: about 30 s
def test_controller_live_streams_what_the_controller_sees_of_an_emulated_dvrk(tmp_path):
    ports = tmp_path / "ports.yaml"
    emulate = subprocess.Popen([sys.executable, "-m", "harness.cli", "emulate", "--free-ports", "--ports-file",
                                str(ports), "--duration", "60"], env=ENV, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    controller = None
    try:
        deadline = time.monotonic() + 30.0
        while not ports.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        controller = subprocess.Popen([sys.executable, "-m", "harness.cli", "controller", "--bench", str(ports),
                                       "--live", "0", "--duration", "40"], env=ENV, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
        line = controller.stdout.readline()
        match = re.match(r"live view: ws://127\.0\.0\.1:(\d+) ", line)
        assert match, line + controller.stderr.read()[-2000:]
        channels, received, _ = asyncio.run(_watch(f"ws://127.0.0.1:{match.group(1)}", time.monotonic() + 30.0,
                                                   CONTROLLER_TOPICS))
    finally:
        for process in (controller, emulate):
            if process is not None:
                process.terminate()
                process.communicate()
    topics = {c["topic"] for c in channels.values()}
    assert CONTROLLER_TOPICS <= topics and {channels[c]["topic"] for c in received} == topics
