"""The socketcand emulator against python-can's own socketcand client, over real loopback TCP.

Only the client's blocking handshake needs a thread; everything else is pumped from the
test. Waits have a transport deadline (a safety net, never asserted).
"""
import itertools
import socket
import threading
import time

import can
import numpy as np
import pytest

from firmware_io.psm_codec import PsmCodec, StateFrame
from harness.emulators.socketcand_server import Limits, SocketcandServer, frame_line

_ids = itertools.count()


@pytest.fixture
def world():
    """A server with channels psm1 and psm2, each an in-process virtual bus, plus a device on each."""
    names = {name: f"sc-test{next(_ids)}-{name}" for name in ("psm1", "psm2")}
    devices = {name: can.Bus(interface="virtual", channel=v, fd=True) for name, v in names.items()}
    server = SocketcandServer({name: (lambda v=v: can.Bus(interface="virtual", channel=v, fd=True))
                               for name, v in names.items()}, grace=0.05)
    server.start()
    yield server, devices
    server.close()
    for bus in devices.values():
        bus.shutdown()


def _deadline(seconds=5.0):
    end = time.monotonic() + seconds
    return lambda: time.monotonic() < end


def connect(server, channel="psm1", now=0.0, interface="socketcand"):
    """A client (python-can's by default), opened while the test pumps the server; returns the bus (or raises)."""
    host, port = server.address
    box = {}

    def open_bus():
        try:
            box["bus"] = can.Bus(interface=interface, host=host, port=port, channel=channel)
        except Exception as error:  # handed to the test thread
            box["error"] = error

    thread = threading.Thread(target=open_bus, daemon=True)
    thread.start()
    alive = _deadline()
    while thread.is_alive() and alive():
        server.pump(now)
        thread.join(0.001)
    if "error" in box:
        raise box["error"]
    return box["bus"]


def pump_until(server, now, poll):
    alive = _deadline()
    while alive():
        server.pump(now)
        result = poll()
        if result is not None:
            return result
    raise AssertionError("nothing arrived before the transport deadline")


def test_handshake_then_frames_flow_once_the_grace_has_passed(world):
    server, devices = world
    client = connect(server, "psm1", now=10.0)
    assert server.sessions("psm1") == 1 and server.sessions("psm2") == 0
    devices["psm1"].send(can.Message(arbitration_id=0x130, data=b"\x01\x02", is_extended_id=False))
    server.pump(10.01)  # inside the grace: drained, not forwarded
    assert server.dropped == 1 and client.recv(timeout=0.05) is None
    devices["psm1"].send(can.Message(arbitration_id=0x130, data=b"\x03\x04", is_extended_id=False))
    server.pump(10.06)
    got = client.recv(timeout=2.0)
    assert (got.arbitration_id, bytes(got.data), got.is_extended_id) == (0x130, b"\x03\x04", False)
    assert server.frames_to_clients == 1
    client.shutdown()


@pytest.mark.parametrize("length", [0, 1, 8, 12, 32, 48, 64])
@pytest.mark.parametrize("extended", [False, True])
def test_frames_of_every_fd_length_cross_both_ways(world, length, extended):
    server, devices = world
    client = connect(server, "psm2")
    rng = np.random.default_rng(length + 100 * extended)
    ident = 0x1ABCDEF if extended else 0x221
    payload = rng.integers(0, 256, size=length, dtype=np.uint8).tobytes()
    client.send(can.Message(arbitration_id=ident, data=payload, is_extended_id=extended, is_fd=length > 8))
    got = pump_until(server, 0.0, lambda: devices["psm2"].recv(timeout=0))
    assert (got.arbitration_id, bytes(got.data), got.is_extended_id, got.is_fd) == (ident, payload, extended, length > 8)
    devices["psm2"].send(can.Message(arbitration_id=ident, data=payload, is_extended_id=extended, is_fd=length > 8))
    server.pump(1.0)
    back = client.recv(timeout=2.0)
    assert (back.arbitration_id, bytes(back.data), back.is_extended_id) == (ident, payload, extended)
    assert not server.rejected
    client.shutdown()


def test_a_burst_of_64_byte_state_frames_decodes_whole_through_the_psm_codec(world):
    """200 STATE frames (160 characters each) in one write: python-can reads 1024-byte chunks,
    so most frames straddle a read boundary and must be reassembled, none dropped."""
    server, devices = world
    server.limits = Limits(frames=200)  # all 200 in one write (the default forwards 32 a pump)
    client = connect(server, "psm1")
    codec = PsmCodec(1)
    rng = np.random.default_rng(5)
    sent = []
    for seq in range(200):
        position, velocity = rng.uniform(-1, 1, 7).tolist(), rng.uniform(-2, 2, 7).tolist()
        devices["psm1"].send(codec.state(seq, position, velocity))
        sent.append((seq, position, velocity))
    server.pump(1.0)
    longest = codec.state(65535, [-1e30] * 7, [-1e30] * 7)
    assert len(frame_line(longest, 9_999_999_999.999999)) < 200  # python-can drops an unfinished message beyond 200 characters
    for seq, position, velocity in sent:
        msg = client.recv(timeout=2.0)
        assert len(msg.data) == 64 and not msg.is_fd  # python-can's parser sets no FD flag; the codec needs none
        frame = codec.decode(msg)
        assert isinstance(frame, StateFrame) and frame.sequence == seq
        np.testing.assert_allclose(frame.position, position, rtol=1e-6)  # float32 on the wire
        np.testing.assert_allclose(frame.velocity, velocity, rtol=1e-6)
    assert client.recv(timeout=0.05) is None
    client.shutdown()


def test_error_frames_reach_the_client_as_error_frames(world):
    server, devices = world
    client = connect(server, "psm1")
    devices["psm1"].send(can.Message(arbitration_id=0x20000004, is_error_frame=True, is_extended_id=True, data=b""))
    server.pump(1.0)
    assert client.recv(timeout=2.0).is_error_frame
    client.shutdown()


def test_an_unknown_channel_is_refused_with_a_message_that_names_it(world):
    server, _ = world
    with pytest.raises(can.CanError, match="could not open bus psm9: this server has psm1, psm2"):
        connect(server, "psm9")
    server.pump(0.0)
    assert server.rejected == {"unknown_channel": 1} and server.sessions() == 0


def _raw_session(server):
    """A hand-driven client: the handshake, then the socket for arbitrary bytes."""
    sock = socket.create_connection(server.address, timeout=2.0)
    for command in (b"", b"< open psm1 >", b"< rawmode >"):
        if command:
            sock.sendall(command)
        alive, reply = _deadline(), b""
        while not reply.endswith(b">") and alive():
            server.pump(0.0)
            sock.settimeout(0.01)
            try:
                reply += sock.recv(256)
            except TimeoutError:
                pass
        assert reply == (b"< hi >" if not command else b"< ok >")
    return sock


def test_bad_input_is_counted_by_reason_and_good_frames_still_pass(world):
    server, devices = world
    sock = _raw_session(server)
    bad = [
        (b"xyz ", "garbage"),
        (b"< send 12 1 1 >", "bad_id"),
        (b"< send 800 1 1 >", "bad_id"),
        (b"< send 123 3 1 2 >", "length_mismatch"),
        (b"< send 123 9 1 2 3 4 5 6 7 8 9 >", "bad_length"),
        (b"< send 123 1 100 >", "bad_byte"),
        (b"< send 0x12 1 1 >", "bad_syntax"),
        (b"< send 123 >", "bad_syntax"),
        (b"< bogus >", "unknown_command"),
        (b"< open psm2 >", "unexpected_command"),
        (b"<>", "unknown_command"),
    ]
    for data, _ in bad:
        sock.sendall(data + b"< send 123 2 a b >")
    sock.sendall(b"< " + b"9" * 600)  # never closed: too long to be a command
    pump_until(server, 0.0, lambda: server.rejected.get("oversized"))
    sock.sendall(b"> < send 124 1 ff >")
    got = []
    alive = _deadline()
    while len(got) < len(bad) + 1 and alive():
        server.pump(0.0)
        while (msg := devices["psm1"].recv(timeout=0)) is not None:
            got.append(msg)
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(0x123, b"\x0a\x0b")] * len(bad) + [(0x124, b"\xff")]
    expected = {}
    for _, reason in bad:
        expected[reason] = expected.get(reason, 0) + 1
    expected["oversized"] = 1
    expected["garbage"] += 1  # the stray '>' after the oversized text
    assert server.rejected == expected
    rng = np.random.default_rng(11)
    sock.sendall(rng.integers(0, 256, size=20_000, dtype=np.uint8).tobytes() + b"> < send 125 0 >")
    msg = pump_until(server, 0.0, lambda: devices["psm1"].recv(timeout=0))
    assert (msg.arbitration_id, bytes(msg.data)) == (0x125, b"")
    other = connect(server, "psm2")  # the server still serves everyone else
    assert server.sessions() == 2
    sock.close()
    other.shutdown()


def test_closed_sessions_release_their_bus_endpoint(world):
    server, devices = world
    client = connect(server, "psm1")
    assert server.sessions("psm1") == 1
    client.shutdown()
    alive = _deadline()
    while server.sessions("psm1") and alive():
        server.pump(0.0)
    assert server.sessions() == 0
    devices["psm1"].send(can.Message(arbitration_id=0x130, data=b"\x01"))  # nobody left to hear it
    server.pump(1.0)
    assert server.frames_to_clients == 0


def test_the_server_listens_on_loopback_only():
    with pytest.raises(ValueError, match="loopback only"):
        SocketcandServer({"psm1": lambda: None}, host="0.0.0.0")


# --- limits: no number of clients may starve the PSMs' loop that pumps the server -------

def _recv_all(sock, alive_for=2.0):
    """What a raw client has been sent until the server closed it (or the transport deadline)."""
    sock.settimeout(0.01)
    data, alive = b"", _deadline(alive_for)
    while alive():
        try:
            chunk = sock.recv(4096)
        except TimeoutError:
            continue
        if not chunk:
            return data, True
        data += chunk
    return data, False


def test_the_fifth_session_on_a_channel_gets_socketcands_error_line(world):
    server, _ = world
    clients = [connect(server, "psm1") for _ in range(4)]
    with pytest.raises(can.CanError, match=r"< error could not open bus psm1: it has 4 sessions, the limit >"):
        connect(server, "psm1")
    other = connect(server, "psm2")  # the limit is per channel
    server.pump(0.0)
    assert server.sessions("psm1") == 4 and server.sessions("psm2") == 1
    assert server.refused == {"session_limit": 1} and not server.rejected
    clients.pop().shutdown()  # one leaves: its place is free again
    alive = _deadline()
    while server.sessions("psm1") == 4 and alive():
        server.pump(0.0)
    clients.append(connect(server, "psm1"))
    assert server.sessions("psm1") == 4 and server.refused == {"session_limit": 1}
    for client in [*clients, other]:
        client.shutdown()


def test_a_session_that_opens_no_channel_is_closed_after_the_idle_timeout(world):
    server, _ = world
    idle = socket.create_connection(server.address, timeout=2.0)
    opened = _raw_session(server)  # accepted at 0.0 too, and in raw mode
    alive = _deadline()
    while server.sessions() < 2 and alive():
        server.pump(0.0)
    server.pump(server.limits.idle_timeout)  # not yet beyond it
    assert server.sessions() == 2
    server.pump(server.limits.idle_timeout + 0.001)
    assert server.sessions() == 1 and server.sessions("psm1") == 1
    assert _recv_all(idle) == (b"< hi >", True)  # greeted, then closed
    assert server.refused == {"idle_timeout": 1}
    idle.close()
    opened.close()


def test_sessions_beyond_the_waiting_limit_queue_until_an_idle_one_goes(world):
    server, _ = world
    limit = server.limits.waiting
    socks = []
    for _ in range(limit + 3):  # pumped in between, as the listen backlog is short
        socks.append(socket.create_connection(server.address, timeout=2.0))
        server.pump(0.0)
    for _ in range(20):
        server.pump(0.0)
    assert server.sessions() == limit  # the others wait in the listen backlog, unanswered
    greeted = [s for s in socks if _recv_all(s, 0.05) == (b"< hi >", False)]
    assert len(greeted) == limit
    alive = _deadline()
    while server.sessions() != 3 and alive():
        server.pump(server.limits.idle_timeout + 1.0)  # the first ones time out; the queued come in
    assert server.sessions() == 3 and server.refused == {"idle_timeout": limit}
    for sock in socks:
        sock.close()


def test_fifty_flooding_clients_leave_each_pump_a_bounded_amount_of_work(world):
    """50 clients that open a channel, flood it with valid frames and never read, while both
    buses flood the other way: what a pump handles stays within the limits."""
    server, devices = world
    limits = server.limits
    flood = b"< send 123 1 ff >" * 2_000
    socks = []
    for n in range(50):
        sock = socket.create_connection(server.address, timeout=2.0)
        sock.setblocking(False)
        sock.send(f"< open psm{n % 2 + 1} >< rawmode >".encode())
        socks.append(sock)
        server.pump(0.0)
    codec = PsmCodec(1)
    for pump in range(200):
        for sock in socks:
            try:
                sock.send(flood)
            except (BlockingIOError, OSError):  # full, or refused and closed
                pass
        for bus in devices.values():
            for seq in range(40):
                bus.send(codec.state(seq, [0.0] * 7, [0.0] * 7))
        server.pump(1.0 + pump * 0.001)
    assert server.sessions("psm1") == server.sessions("psm2") == limits.per_channel
    assert server.refused == {"session_limit": 50 - 2 * limits.per_channel}
    assert server.frames_to_bus > 1000 and server.frames_to_clients > 1000 and not server.rejected
    busiest = server.busiest
    most_sessions = 2 * limits.per_channel + limits.waiting
    assert busiest.accepted <= limits.accepts and busiest.sessions <= most_sessions
    assert busiest.bytes_read <= most_sessions * limits.read_bytes
    assert busiest.commands <= most_sessions * limits.commands and busiest.frames_to_bus <= busiest.commands
    assert busiest.frames_to_clients <= 2 * limits.per_channel * limits.frames
    for sock in socks:
        sock.close()
