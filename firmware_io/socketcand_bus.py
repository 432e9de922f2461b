"""A socketcand raw-mode client for the 1 kHz joint bus: `can.Bus(interface="ciac-socketcand", host=..., port=..., channel=...)`.

Why a second client beside python-can's `socketcand`: at wall clock each arm polls and
sends every millisecond, and python-can's client spends about 50 us a poll and 40 us a
send here (a select and a recv per call, every debug line formatted, per-byte text work),
which for two arms was most of a dry-run tick, and each of its system calls is one more
point where the tick hands the GIL to a worker (issue 12, point 5). This one reads
everything the kernel holds with one non-blocking `recv` when its inbox is empty, parses
the lines into messages in C (`firmware_io/_psm_wire.c`: the Python parse and
`can.Message(...)` were about 8 us a frame at wall clock), and writes each frame with one
`send` of a line formatted in C too (python-can's f-strings and per-byte join were 5.6 us
for a 64-byte setpoint frame here); both calls keep the GIL (firmware_io.socket_io).

The bytes are python-can's: a frame goes out as python-can 4.6's client writes it
(`< send ID LEN B0 B1 ... >`, LEN and bytes in unpadded hex; tests/test_socketcand_bus.py
compares the two clients' bytes), and the server's `< frame ID SECONDS.USECS HEXDATA >`
and `< error ID SECONDS.USECS >` become the same `can.Message`s, except that a frame
longer than 8 bytes is marked `is_fd` (only CAN FD has such frames; python-can leaves the
flag off). The handshake (`< hi >`, `< open CHANNEL >`, `< rawmode >`, each answered
`< ok >`) reads whole lines, so a frame in the same TCP segment as an `< ok >` is kept,
not a failed handshake. A line that is not a frame is counted in `malformed` and skipped.

A closed or reset connection raises `can.CanOperationError` from `recv` and `send`,
which `PsmClient` counts (`recv_error`, `send_errors`); what was already read is handed
out first. Registered through the `can.interface` entry point in pyproject.toml, so a
bench file picks it with `interface: ciac-socketcand`.
"""
from __future__ import annotations

import select
import socket
import time
from collections import deque
from typing import Any

import can
from can.bus import LOG

from firmware_io._psm_wire import socketcand_frames, socketcand_send_line
from firmware_io.socket_io import SendQueue, read_available

#: an unterminated line longer than this is garbage (a 64-byte frame's line is ~160 chars)
_LONGEST_LINE = 512


class SocketcandBus(can.BusABC):
    """One client session on a socketcand daemon's `channel`, in raw mode."""

    def __init__(self, channel: str, host: str, port: int, connect_timeout: float = 10.0,
                 tcp_tune: bool = True, **kwargs: Any) -> None:
        """`tcp_tune` is python-can's option; here TCP_NODELAY is always on (a setpoint must
        leave at once), so it is accepted for bench files written for either client."""
        self.channel = channel
        self.channel_info = f"ciac-socketcand on {channel}@{host}:{port}"
        self.malformed = 0  # lines from the daemon that were not a frame
        self._buffer = b""
        self._inbox: deque[can.Message] = deque()
        self._drained = False  # the last read found the kernel's buffer empty after its data
        self._sock = _connect(host, int(port), connect_timeout)
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._handshake(channel, connect_timeout)
        except BaseException:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._out = SendQueue(self._sock)
        super().__init__(channel=channel, **kwargs)

    def _handshake(self, channel: str, timeout: float) -> None:
        self._sock.settimeout(timeout)
        for command in (None, f"< open {channel} >", "< rawmode >"):
            if command is not None:
                self._sock.sendall(command.encode("ascii"))
            reply = self._line()
            wanted = "< hi >" if command is None else "< ok >"
            if reply != wanted:
                raise can.CanInitializationError(f"socketcand answered {reply!r} to {command or 'the connection'}, "
                                                 f"expected {wanted!r}")

    def _line(self) -> str:
        """The next whole `< ... >` line of the handshake (blocking, within the socket's timeout)."""
        while b">" not in self._buffer:
            data = self._sock.recv(4096)
            if not data:
                raise can.CanInitializationError("socketcand closed the connection during the handshake")
            self._buffer += data
        line, _, self._buffer = self._buffer.partition(b">")
        return (line + b">").strip().decode("ascii", "replace")

    # --- receiving ------------------------------------------------------------------
    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's `recv`; a poll (`timeout=0`) with no filters set skips its clock reads and loop."""
        if timeout == 0 and self._filters is None:
            msg = self._recv_internal(0)[0]
            if msg is not None and LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):  # python-can's trace, when on
                LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
            return msg
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        inbox = self._inbox
        if inbox:
            return inbox.popleft(), False
        if timeout == 0 and self._drained:
            # the read that filled the inbox emptied the kernel's buffer: the poll that took
            # those frames ends here, and the next one reads again (one system call a poll)
            self._drained = False
            return None, False
        if timeout != 0 and not select.select([self._sock], [], [], timeout)[0]:
            return None, False
        self._read()
        return (inbox.popleft() if inbox else None), False

    def _read(self) -> None:
        """Take what the kernel holds, then parse every complete line into the inbox."""
        data, still_open = read_available(self._sock)
        self._parse(self._buffer + data if self._buffer else data)
        self._drained = bool(self._inbox) and still_open
        if not still_open and not self._inbox:  # what arrived before the loss is handed out first
            raise can.CanOperationError("socketcand connection closed or reset")

    def _parse(self, text: bytes) -> None:
        """Every whole line of `text` into the inbox (compiled: `_psm_wire.socketcand_frames`);
        the unfinished rest waits for the next read."""
        messages, self._buffer, malformed = socketcand_frames(text, self.channel, can.Message, _LONGEST_LINE)
        self.malformed += malformed
        self._inbox.extend(messages)

    # --- sending --------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Write one frame as python-can's client does; `timeout` is ignored (the socket never blocks)."""
        line = socketcand_send_line(msg.arbitration_id, msg.is_extended_id, msg.dlc, msg.data)
        if not self._out.send(line):
            problem = "the connection is closed" if not self._out.open else "its send backlog is full"
            raise can.CanOperationError(f"socketcand frame not sent: {problem}")

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._sock.close()


def _connect(host: str, port: int, timeout: float) -> socket.socket:
    """A TCP connection to the daemon, retried (a daemon may still be starting) for `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return socket.create_connection((host, port), timeout=max(0.1, deadline - time.monotonic()))
        except OSError as error:
            if time.monotonic() >= deadline:
                raise can.CanInitializationError(f"socketcand at {host}:{port} not reachable: {error}") from error
            time.sleep(0.05)
