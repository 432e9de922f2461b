"""The project's socketcand client (`ciac-socketcand`) against python-can's, over real loopback TCP.

Both clients talk to the same daemons: `SocketcandServer` (the emulator's) and a scripted
one in the test that records the bytes a client writes and sends exactly the bytes a test
wants (split lines, garbage, a close). Waits have a transport deadline (a safety net,
never asserted).
"""
import socket
import threading
import time

import can
import pytest

from firmware_io.psm_codec import PsmCodec
from firmware_io.socketcand_bus import SocketcandBus
from test_socketcand_server import connect, world  # noqa: F401  (world: the fixture, a server with psm1, psm2)

HANDSHAKE_REPLIES = (b"< ok >", b"< ok >")


def _deadline(seconds=5.0):
    end = time.monotonic() + seconds
    return lambda: time.monotonic() < end


def open_on_server(server, interface, channel="psm1"):
    return connect(server, channel, interface=interface)


class ScriptedDaemon:
    """A listening socket; `accept(interface)` opens a client on it and returns (bus, the daemon's end)."""

    def __init__(self):
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(5.0)
        self.port = self.listener.getsockname()[1]

    def accept(self, interface="ciac-socketcand", replies=HANDSHAKE_REPLIES):
        box = {}

        def open_bus():
            try:
                box["bus"] = can.Bus(interface=interface, host="127.0.0.1", port=self.port, channel="psm1")
            except Exception as error:
                box["error"] = error

        thread = threading.Thread(target=open_bus, daemon=True)
        thread.start()
        conn, _ = self.listener.accept()
        conn.settimeout(5.0)
        conn.sendall(b"< hi >")
        for expected, reply in zip((b"< open psm1 >", b"< rawmode >"), replies):
            assert read_exactly(conn, len(expected)) == expected
            conn.sendall(reply)
        thread.join(5.0)
        if "error" in box:
            conn.close()
            raise box["error"]
        return box["bus"], conn

    def close(self):
        self.listener.close()


@pytest.fixture
def daemon():
    d = ScriptedDaemon()
    yield d
    d.close()


def read_exactly(conn, n):
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        assert chunk, "the client closed the connection"
        data += chunk
    return data


def receive(bus, count, pump=lambda: None):
    """`count` frames from `bus`, polling as the controller does (recv with timeout 0)."""
    got, alive = [], _deadline()
    while len(got) < count and alive():
        pump()
        while (msg := bus.recv(timeout=0)) is not None:
            got.append(msg)
        time.sleep(0.001)
    return got


def bus_frames():
    state = PsmCodec(1).state(7, [0.1, -0.2, 0.12, 0.3, -0.4, 0.5, 0.6], [0.0] * 7)
    state.timestamp = 0.25
    return [
        state,  # 64 bytes, CAN FD
        can.Message(arbitration_id=0x123, data=bytes(range(8)), is_extended_id=False, timestamp=1.5),
        can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False, timestamp=2.0),
        can.Message(arbitration_id=0x1ABCDE, data=bytes(range(12)), is_extended_id=True, is_fd=True, timestamp=3.25),
        can.Message(arbitration_id=0x80, is_error_frame=True, timestamp=4.0),
    ]


def test_frames_from_the_daemon_are_the_messages_python_cans_client_builds(world):  # noqa: F811
    server, devices = world
    ours, theirs = open_on_server(server, "ciac-socketcand"), open_on_server(server, "socketcand")
    try:
        sent = bus_frames()
        for _ in range(int(0.2 / 0.001)):  # past the server's grace after raw mode
            server.pump(1.0)
            time.sleep(0.001)
        for msg in sent:
            devices["psm1"].send(msg)
        pump = lambda: server.pump(5.0)  # noqa: E731
        mine, reference = receive(ours, len(sent), pump), receive(theirs, len(sent), pump)
    finally:
        ours.shutdown()
        theirs.shutdown()
    assert len(mine) == len(reference) == len(sent)
    for a, b, original in zip(mine, reference, sent):
        assert (a.arbitration_id, bytes(a.data), a.dlc, a.is_extended_id, a.is_error_frame, a.timestamp) == \
               (b.arbitration_id, bytes(b.data), b.dlc, b.is_extended_id, b.is_error_frame, b.timestamp)
        assert a.is_fd == (len(a.data) > 8) and not b.is_fd  # python-can leaves the FD flag off
        assert a.is_rx and a.channel == "psm1"
        if not original.is_error_frame:
            assert bytes(a.data) == bytes(original.data)
    state = PsmCodec(1).decode(mine[0])
    assert state.sequence == 7 and state.position[2] == pytest.approx(0.12)


def test_what_it_writes_is_python_cans_bytes(daemon):
    frames = [m for m in bus_frames() if not m.is_error_frame]
    written = {}
    for interface in ("ciac-socketcand", "socketcand"):
        bus, conn = daemon.accept(interface)
        try:
            for msg in frames:
                bus.send(msg)
            expected_end = b">" * len(frames)
            data, alive = b"", _deadline()
            while data.count(b">") < len(expected_end) and alive():
                data += conn.recv(65536)
            written[interface] = data
        finally:
            bus.shutdown()
            conn.close()
    assert written["ciac-socketcand"] == written["socketcand"]
    assert written["ciac-socketcand"].startswith(b"< send 120 40 7 0 ")  # 64 bytes: LEN in unpadded hex


def test_frames_it_sends_reach_the_bus_whole(world):  # noqa: F811
    server, devices = world
    bus = open_on_server(server, "ciac-socketcand", channel="psm2")
    try:
        sent = [m for m in bus_frames() if not m.is_error_frame]
        for msg in sent:
            bus.send(msg)
        got = receive(devices["psm2"], len(sent), lambda: server.pump(1.0))
    finally:
        bus.shutdown()
    assert [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd) for m in got] == \
           [(m.arbitration_id, bytes(m.data), m.is_extended_id, len(m.data) > 8) for m in sent]


def test_a_line_split_across_segments_waits_and_garbage_is_counted(daemon):
    bus, conn = daemon.accept()
    try:
        conn.sendall(b"< frame 101 1.0000")
        time.sleep(0.05)
        assert bus.recv(timeout=0) is None  # half a line: nothing yet
        conn.sendall(b"00 AABB >< banana >< frame 7FF 2.000000  >< frame 12 x 00 >")
        got = receive(bus, 2)
    finally:
        bus.shutdown()
        conn.close()
    assert [(m.arbitration_id, bytes(m.data), m.timestamp) for m in got] == [(0x101, b"\xaa\xbb", 1.0), (0x7FF, b"", 2.0)]
    assert bus.malformed == 2  # "< banana >" and a frame with a bad timestamp


def test_a_frame_in_the_segment_of_the_raw_mode_reply_is_kept(daemon):
    bus, conn = daemon.accept(replies=(b"< ok >", b"< ok >< frame 101 1.000000 01 >"))
    try:
        got = receive(bus, 1)
    finally:
        bus.shutdown()
        conn.close()
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(0x101, b"\x01")]


def test_a_refused_channel_names_the_reply(world):  # noqa: F811
    server, _ = world
    with pytest.raises(can.CanInitializationError, match="could not open"):
        open_on_server(server, "ciac-socketcand", channel="psm9")


def test_a_closed_daemon_hands_out_what_came_then_raises(daemon):
    bus, conn = daemon.accept()
    try:
        conn.sendall(b"< frame 101 1.000000 0102 >")
        conn.close()
        got = receive(bus, 1)
        assert [bytes(m.data) for m in got] == [b"\x01\x02"]
        with pytest.raises(can.CanOperationError, match="connection closed"):
            for _ in range(100):
                bus.recv(timeout=0)
                time.sleep(0.001)
        with pytest.raises(can.CanOperationError, match="not sent"):
            for _ in range(100):  # the first sends may still reach the kernel before the reset comes back
                bus.send(can.Message(arbitration_id=0x102, data=b"\x00", is_extended_id=False))
                time.sleep(0.001)
    finally:
        bus.shutdown()


def test_an_unreachable_daemon_is_an_initialization_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, never listening: refused
    with pytest.raises(can.CanInitializationError, match="not reachable"):
        SocketcandBus("psm1", "127.0.0.1", port, connect_timeout=0.2)


def _reference_line(line: bytes, channel: str) -> can.Message | None:
    """What a socketcand line means, in plain Python (the specification the C parser meets)."""
    parts = line.split()
    try:
        if parts[0] != b"<":
            return None
        kind, ident, stamp = parts[1], parts[2], float(parts[3])
        if kind == b"frame" and len(parts) <= 5:
            data = bytearray.fromhex(parts[4].decode("ascii")) if len(parts) == 5 else bytearray()
            return can.Message(timestamp=stamp, arbitration_id=int(ident, 16), data=data, dlc=len(data),
                               is_extended_id=len(ident) != 3, is_fd=len(data) > 8, is_rx=True, channel=channel)
        if kind == b"error" and len(parts) == 4:
            return can.Message(timestamp=stamp, arbitration_id=int(ident, 16) & 0x1FFFFFFF, is_error_frame=True,
                               data=bytearray(1), dlc=1, is_extended_id=True, is_rx=True, channel=channel)
    except (IndexError, ValueError, UnicodeDecodeError):
        pass
    return None


def test_the_compiled_line_parser_reads_every_line_as_the_plain_python_specification_does():
    import math
    import random

    from firmware_io._psm_wire import socketcand_frames

    rng = random.Random(7)
    words = [b"<", b"frame", b"error", b"123", b"1F334455", b"0x1F", b"-7", b"1_F", b"zz", b"1.5", b"inf", b"nan",
             b"1e3", b"-0", b"0011aabbCC", b"abc", b"\xff\xfe", b"", b"0" * 80, b"12\x0034"]
    lines = [b"< frame 123 1.250000 0011AABB ", b"< error 1F334455 2.5 ", b"< frame 7FF 0.0 ", b" < hi "]
    kinds, idents = [b"frame", b"error", b"frame", b"hi"], [b"123", b"7FF", b"1F334455", b"0x1F", b"-7", b"1_F", b"zz", b"1"]
    stamps, datas = [b"1.5", b"inf", b"nan", b"1e3", b"-0", b"x", b"12\x0034"], [b"0011aabbCC", b"abc", b"\xff\xfe", b"", b"0" * 80]
    for _ in range(3000):
        if rng.random() < 0.2:  # anything
            picked = [rng.choice(words) for _ in range(rng.randint(0, 7))]
        else:  # a frame or error line with one part or none off
            picked = [b"<", rng.choice(kinds), rng.choice(idents), rng.choice(stamps)]
            picked += [rng.choice(datas)] * rng.randint(0, 1) + [b"extra"] * (rng.random() < 0.1)
        lines.append(rng.choice([b" ", b"\t", b"\r\n", b"  "]).join(picked))
    text = b">".join(lines) + b">< frame 123 3.0 00"
    messages, rest, malformed = socketcand_frames(text, "psm1", can.Message, 512)
    expected = [_reference_line(line, "psm1") for line in lines]
    wanted = [m for m in expected if m is not None]
    assert rest == b"< frame 123 3.0 00" and malformed == expected.count(None)
    assert len(messages) == len(wanted) > 100
    for got, want in zip(messages, wanted):
        assert got.equals(want, timestamp_delta=None)
        assert got.timestamp == want.timestamp or (math.isnan(got.timestamp) and math.isnan(want.timestamp))
        assert (got.is_fd, got.is_rx, got.channel, got.dlc, got.is_error_frame) == \
               (want.is_fd, want.is_rx, want.channel, want.dlc, want.is_error_frame)
    _, rest, malformed = socketcand_frames(b"< frame 123 1.0 " + b"0" * 600, "psm1", can.Message, 512)
    assert (rest, malformed) == (b"", 1)  # an unfinished line beyond the longest is dropped, counted


def test_the_compiled_send_line_is_python_cans_f_string_for_every_frame():
    """python-can 4.6's client writes f"< send {ident} {dlc:X} {hexed} >" (ident 08X extended,
    03X standard, each byte {:x}); the C line equals it for random ids, lengths and data,
    including data shorter than its dlc."""
    import random

    from firmware_io._psm_wire import socketcand_send_line

    rng = random.Random(11)
    for _ in range(3000):
        extended = rng.random() < 0.5
        ident = rng.getrandbits(32)
        data = bytearray(rng.getrandbits(8) for _ in range(rng.choice([0, 1, 8, 12, 48, 64, rng.randint(0, 64)])))
        length = len(data) if rng.random() < 0.9 else rng.randint(0, 70)
        masked = f"{ident & 0x1FFFFFFF:08X}" if extended else f"{ident & 0x7FF:03X}"
        hexed = " ".join(f"{b:x}" for b in data[:length])
        assert socketcand_send_line(ident, extended, length, data) == f"< send {masked} {length:X} {hexed} >".encode()
    with pytest.raises(ValueError, match="length"):
        socketcand_send_line(0x123, False, -1, b"")
    with pytest.raises(ValueError, match="at most 64"):
        socketcand_send_line(0x123, False, 65, bytes(65))
