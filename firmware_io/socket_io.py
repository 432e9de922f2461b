"""Non-blocking TCP reads and whole-frame writes for the 1 kHz links (sigma.7, socketcand).

Both ends of every TCP link in the project poll: `read_available` takes what the kernel
holds without waiting, `SendQueue` writes whole frames without ever blocking or tearing
one. Their system calls are the compiled `recv_now`/`send_now` (firmware_io/_socket_io.c),
which keep the GIL: Python's own socket methods release it around each call, and at wall
clock the control thread then waits up to a switch interval for a busy worker thread to
hand it back, at every call (the C file says more).
"""
from __future__ import annotations

import socket

from firmware_io._socket_io import recv_now, send_now

_RECV_CHUNK = 65536


def read_available(sock: socket.socket) -> tuple[bytes, bool]:
    """Every byte the socket holds now, and whether the peer is still there.

    A TCP recv returns all that is queued up to the buffer size, so a short read means the
    queue was empty (one system call per poll in the usual case). A reset or an orderly
    close both end the link; neither raises, because a silent peer is something the
    caller's supervisor handles, not a crash.
    """
    chunks: list[bytes] = []
    fd = sock.fileno()  # -1 once closed: recv then fails with EBADF
    while True:
        try:
            chunk = recv_now(fd, _RECV_CHUNK)
        except OSError:  # ECONNRESET, ETIMEDOUT, EBADF after close
            return b"".join(chunks), False
        if chunk is None:
            return b"".join(chunks), True
        if not chunk:
            return b"".join(chunks), False
        chunks.append(chunk)
        if len(chunk) < _RECV_CHUNK:
            return b"".join(chunks), True


class SendQueue:
    """Writes whole frames to a socket without ever blocking or tearing a frame.

    What the kernel will not take now waits here and goes out first on the next flush.
    If the peer stops reading, the backlog is capped (`limit` bytes): new frames are then
    dropped and counted, since a late force or state sample is worth less than a fresh one.
    """

    def __init__(self, sock: socket.socket, limit: int = 64 * 1024) -> None:
        self._sock = sock
        self._pending = bytearray()
        self._limit = limit
        self.bytes_sent = 0
        self.dropped_frames = 0
        self.open = True

    def __len__(self) -> int:
        return len(self._pending)

    def send(self, frame: bytes) -> bool:
        """Queue one frame and flush; False if it was dropped (backlog full) or the link is down."""
        if not self.open or len(self._pending) + len(frame) > self._limit:
            self.dropped_frames += 1
            return False
        self._pending += frame
        return self.flush()

    def flush(self) -> bool:
        """Hand the kernel as much of the backlog as it takes; False once the link is down."""
        while self.open and self._pending:
            try:
                sent = send_now(self._sock.fileno(), self._pending)
            except OSError:  # EPIPE, ECONNRESET, EBADF after close
                self.open = False
                break
            if not sent:  # the kernel's buffer is full now
                break
            self.bytes_sent += sent
            del self._pending[:sent]
        return self.open
