"""A socketcand server on loopback: a socketcand client in another process reaches an in-process bus.

Why it exists: `ciac-harness emulate` keeps both PSMs and their buses in one process and
the controller runs in another. This kernel has no vcan, and python-can's udp_multicast
would leave loopback, so the bus crosses the process boundary as socketcand's ASCII
protocol over TCP on 127.0.0.1. The controller's side is either python-can's own client
(`interface: socketcand` in a bench file) or the project's leaner one of the same bytes
(`interface: ciac-socketcand`, firmware_io/socketcand_bus.py), which emulate's bench uses.

The protocol, raw mode only, exactly as python-can 4.6's client speaks it:

    server  < hi >                         on accept
    client  < open CHANNEL >               server  < ok >  (unknown: < error ... >, closed)
    client  < rawmode >                    server  < ok >
    client  < send ID LEN B0 B1 ... >      ID 3 hex digits (standard) or 8 (extended);
                                           LEN and every byte in hex (python-can writes
                                           `{len:X}` and `{b:x}`; socketcand reads LEN as
                                           decimal, which agrees only up to 9 bytes)
    server  < frame ID SECONDS.USECS HEXDATA >   data as one contiguous hex string
    server  < error ID SECONDS.USECS >           a CAN error frame
                                           (stamped with the caller's clock when the
                                           pump takes the frame off the bus)

Each session gets its own endpoint on the channel's bus (`channels[name]()`), as
socketcand opens a socket per client. Neither side of raw mode carries CAN FD flags,
so a frame longer than 8 bytes (only FD has those) goes onto the bus as FD; bit-rate
switching is unknown and left off.

`pump(now)` never blocks: it accepts, reads commands and sends them on the bus, and
forwards the bus's frames. Bad input is counted in `rejected` by reason and never
answered: python-can would take any reply for a frame. Frames wait `grace` s after the
raw-mode `< ok >` before being forwarded, because python-can's client reads that reply
with one recv() and compares it for equality: a frame in the same segment would fail
its handshake. Frames drained in that window (or before raw mode) count in `dropped`.

The caller's loop is the PSMs' 1 kHz loop, so no number of clients may starve it
(`Limits`). A channel takes at most `per_channel` sessions: one more is answered
`< error could not open bus ... >` (python-can raises it as a CanError) and closed. At
most `waiting` sessions may be without a channel; further connections wait in the
listen backlog until one goes, and a session that opens no channel within
`idle_timeout` s is closed. One `pump` accepts at most `accepts` connections, and of
each session handles at most `commands` commands (holding at most `read_bytes` of its
text; the rest waits in the kernel, so TCP slows the sender) and forwards it at most
`frames` bus frames (the rest wait on the bus for the next pump). Refusals are counted in `refused` by reason;
`work` holds what the last pump handled and `busiest` the most of each in any pump.
"""
from __future__ import annotations

import math
import re
import select
import socket
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from itertools import repeat

import can
from can.util import CAN_FD_DLC

from firmware_io._socket_io import recv_now
from firmware_io.socket_io import SendQueue
from firmware_io.net import is_loopback

#: an unterminated command longer than this is garbage (the longest valid one is ~210 chars)
MAX_COMMAND = 512
#: a send's tokens after the verb, joined by single spaces: each 1 to 8 hex digits
_HEX_TOKENS = re.compile(r"[0-9A-Fa-f]{1,8}(?: [0-9A-Fa-f]{1,8})*")
_VALID_LENGTHS = frozenset(CAN_FD_DLC)


@dataclass(frozen=True)
class Limits:
    """How much of the PSMs' loop the bridge's clients may take (see the module docstring)."""

    per_channel: int = 4
    waiting: int = 8
    idle_timeout: float = 2.0  # s; python-can opens its channel within milliseconds
    accepts: int = 4
    read_bytes: int = 4096  # a session's unhandled text, at most
    commands: int = 16  # a controller sends 1-3 a tick
    frames: int = 32  # a PSM sends 1-2 a tick

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"Limits.{f.name} must be positive and finite, got {value!r}")


@dataclass
class PumpWork:
    """What one `pump` handled; bounded by `Limits` whatever the clients do."""

    sessions: int = 0
    accepted: int = 0
    bytes_read: int = 0
    commands: int = 0
    frames_to_bus: int = 0
    frames_to_clients: int = 0

    def peak(self, other: PumpWork) -> None:
        """Keep the larger of each figure."""
        for f in fields(self):
            setattr(self, f.name, max(getattr(self, f.name), getattr(other, f.name)))


def frame_line(msg: can.Message, stamp: float) -> str:
    """One bus frame as socketcand sends it in raw mode, stamped `stamp` (s)."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    if msg.is_error_frame:
        return f"< error {ident} {stamp:.6f} >"
    return f"< frame {ident} {stamp:.6f} {bytes(msg.data).hex().upper()} >"


def _read_some(sock: socket.socket, limit: int) -> tuple[bytes, bool]:
    """At most `limit` bytes from a socket that select() found readable, and whether the
    peer is still there (nothing to read from a readable socket is its close). The recv
    keeps the GIL, as the links' own reads do (firmware_io.socket_io)."""
    try:
        data = recv_now(sock.fileno(), limit)
    except OSError:  # ECONNRESET
        return b"", False
    if data is None:
        return b"", True
    return data, bool(data)


@dataclass(eq=False)
class _Session:
    sock: socket.socket
    tx: SendQueue
    accepted_at: float
    phase: str = "open"  # open -> mode -> raw
    channel: str | None = None
    bus: can.BusABC | None = None
    raw_since: float = 0.0
    pending: str = ""
    in_garbage: bool = False
    closing: bool = False


class SocketcandServer:
    """Serves `channels` (name -> factory of a new endpoint on that bus) on 127.0.0.1:`port`."""

    def __init__(self, channels: Mapping[str, Callable[[], can.BusABC]], host: str = "127.0.0.1",
                 port: int = 0, grace: float = 0.1, limits: Limits = Limits()) -> None:
        if not is_loopback(host):
            raise ValueError(f"the socketcand emulator listens on loopback only, not {host!r}")
        if not channels:
            raise ValueError("a socketcand server needs at least one channel")
        self.channels = dict(channels)
        self.host, self.port, self.grace, self.limits = host, port, grace, limits
        self.rejected: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self.work = PumpWork()
        self.busiest = PumpWork()
        self.frames_to_bus = 0
        self.frames_to_clients = 0
        self.dropped = 0
        self._listener: socket.socket | None = None
        self._sessions: list[_Session] = []
        self._verbs = {("open", "open"): self._open, ("mode", "rawmode"): self._rawmode, ("raw", "send"): self._send}

    @property
    def address(self) -> tuple[str, int]:
        if self._listener is None:
            raise RuntimeError("SocketcandServer.start() first")
        return self._listener.getsockname()[:2]

    def start(self) -> tuple[str, int]:
        """Listen (port 0 picks a free one); returns the bound address."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, self.port))
        listener.listen(8)
        listener.setblocking(False)
        self._listener = listener
        return self.address

    def sessions(self, channel: str | None = None) -> int:
        """Open sessions (on `channel`, or on any channel or none yet)."""
        return sum(1 for s in self._sessions if channel is None or s.channel == channel)

    def pump(self, now: float) -> None:
        """Accept, read and forward whatever is ready now, within `limits`; never blocks."""
        if self._listener is None:
            return
        self.work = work = PumpWork()
        readable, _, _ = select.select([self._listener, *(s.sock for s in self._sessions)], [], [], 0)
        if self._listener in readable:
            self._accept(now)
        work.sessions = len(self._sessions)
        for session in list(self._sessions):
            still_open = True
            room = self.limits.read_bytes - len(session.pending)  # a full backlog waits in the kernel
            if session.sock in readable and room > 0:  # one select instead of a failing recv per idle socket
                data, still_open = _read_some(session.sock, room)
                work.bytes_read += len(data)
                session.pending += data.decode("latin-1")
            if session.pending:
                self._parse(session, now)
            if session.bus is not None:
                self._forward(session, now)
            elif now - session.accepted_at > self.limits.idle_timeout and not session.closing:
                self.refused["idle_timeout"] += 1
                session.closing = True
            if session.closing or not still_open or not session.tx.flush():
                self._close(session)
        self.busiest.peak(work)

    def _accept(self, now: float) -> None:
        """Up to `limits.accepts` connections, while fewer than `limits.waiting` sessions have
        no channel yet; the others wait in the listen backlog for the idle ones to go."""
        waiting = sum(1 for s in self._sessions if s.channel is None)
        for _ in range(min(self.limits.accepts, self.limits.waiting - waiting)):
            try:
                conn, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            session = _Session(conn, SendQueue(conn), now)
            self._sessions.append(session)
            self.work.accepted += 1
            session.tx.send(b"< hi >")

    def _parse(self, session: _Session, now: float) -> None:
        """Handle up to `limits.commands` of the session's pending commands; the rest waits."""
        buffer, pos, size = session.pending, 0, len(session.pending)
        for _ in range(self.limits.commands):
            start = buffer.find("<", pos)
            if not session.in_garbage and buffer[pos:size if start < 0 else start].strip():
                self.rejected["garbage"] += 1
                session.in_garbage = True
            if start < 0:
                pos = size
                break
            end = buffer.find(">", start)
            if end < 0:
                if size - start > MAX_COMMAND:
                    self.rejected["oversized"] += 1
                    pos = size
                else:
                    pos = start
                break
            session.in_garbage = False
            self.work.commands += 1
            self._command(session, buffer[start + 1:end].split(), now)
            pos = end + 1
        session.pending = buffer[pos:]

    def _command(self, session: _Session, tokens: list[str], now: float) -> None:
        if session.closing:
            return
        verb = tokens[0] if tokens else ""
        handler = self._verbs.get((session.phase, verb))
        if handler is None:
            known = any(v == verb for _, v in self._verbs)
            self.rejected["unexpected_command" if known else "unknown_command"] += 1
            return
        handler(session, tokens, now)

    def _open(self, session: _Session, tokens: list[str], now: float) -> None:
        if len(tokens) != 2:
            self.rejected["bad_syntax"] += 1
            return
        name = tokens[1]
        if name not in self.channels:
            self.rejected["unknown_channel"] += 1
            served = ", ".join(sorted(self.channels))
            session.tx.send(f"< error could not open bus {name}: this server has {served} >".encode())
            session.closing = True
            return
        if self.sessions(name) >= self.limits.per_channel:
            self.refused["session_limit"] += 1
            session.tx.send(f"< error could not open bus {name}: it has {self.limits.per_channel} sessions, "
                            "the limit >".encode())
            session.closing = True
            return
        session.channel, session.bus, session.phase = name, self.channels[name](), "mode"
        session.tx.send(b"< ok >")

    def _rawmode(self, session: _Session, tokens: list[str], now: float) -> None:
        session.phase, session.raw_since = "raw", now
        session.tx.send(b"< ok >")

    def _send(self, session: _Session, tokens: list[str], now: float) -> None:
        # whole-line checks and C-level maps: this runs for every joint-bus frame, 2 per ms
        if len(tokens) < 3 or not _HEX_TOKENS.fullmatch(" ".join(tokens[1:])):
            self.rejected["bad_syntax"] += 1
            return
        ident, length, data = tokens[1], int(tokens[2], 16), tokens[3:]
        extended = len(ident) == 8
        can_id = int(ident, 16)
        if len(ident) not in (3, 8) or can_id > (0x1FFFFFFF if extended else 0x7FF):
            self.rejected["bad_id"] += 1
            return
        if max(map(len, data), default=0) > 2:
            self.rejected["bad_byte"] += 1
            return
        if length not in _VALID_LENGTHS:
            self.rejected["bad_length"] += 1
            return
        if len(data) != length:
            self.rejected["length_mismatch"] += 1
            return
        msg = can.Message(arbitration_id=can_id, is_extended_id=extended, data=bytes(map(int, data, repeat(16))),
                          is_fd=length > 8)
        try:
            session.bus.send(msg, timeout=0)
        except can.CanError:
            self.rejected["bus_send_failed"] += 1
            return
        self.frames_to_bus += 1
        self.work.frames_to_bus += 1

    def _forward(self, session: _Session, now: float) -> None:
        lines = []
        live = session.phase == "raw" and now - session.raw_since >= self.grace
        for _ in range(self.limits.frames):  # the rest wait on the bus for the next pump
            msg = session.bus.recv(timeout=0)
            if msg is None:
                break
            if live:
                lines.append(frame_line(msg, now))  # when the server took it, as socketcand stamps
            else:
                self.dropped += 1
        if lines and session.tx.send("".join(lines).encode()):
            self.frames_to_clients += len(lines)
            self.work.frames_to_clients += len(lines)

    def _close(self, session: _Session) -> None:
        session.sock.close()
        if session.bus is not None:
            session.bus.shutdown()
        self._sessions.remove(session)

    def close(self) -> None:
        for session in list(self._sessions):
            self._close(session)
        if self._listener is not None:
            self._listener.close()
            self._listener = None
