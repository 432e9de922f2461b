"""The controller's side of the sigma.7 link: a non-blocking TCP client and its contract.

The device side (emulator in CI, a Force Dimension SDK bridge in the lab) streams STATE
frames at 1 kHz; the control loop must never wait for them. `Sigma7Client.poll()` drains
whatever the kernel holds, keeps only the newest valid state, and stamps when it arrived
on the injected clock, so the watchdog (`stale()`) is a deadline in the controller's own
time. A lost connection is a state (`connected = False`), not an exception, so the
supervisor can hold the arm instead of the loop crashing; `health()` gives the supervisor
the sample's age and the decoder's integrity rejects (the ordering rejects of a jittery
link left out) in one `MasterHealth` refreshed in place. Frames and the decoder live in
`firmware_io.sigma7_frames` and are re-exported here.
"""
from __future__ import annotations

import math
import socket
from collections import Counter
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from firmware_io.clock import Clock
from firmware_io.socket_io import SendQueue, read_available
from firmware_io.sigma7_auth import decode_hello, encode_hello, new_nonce, session_keys
from firmware_io.sigma7_frames import (
    HELLO_SIZE,
    MAX_FRAME,
    ORTHONORMAL_TOL,
    REJECT_REASONS,
    Buttons,
    ForceCommand,
    FrameType,
    Sigma7State,
    StreamDecoder,
    encode_force,
    encode_frame,
    encode_state,
    state_payload,
)

__all__ = [
    "MAX_FRAME", "ORTHONORMAL_TOL", "REJECT_REASONS", "Buttons", "ForceCommand", "FrameType",
    "ORDERING_REJECTS", "HapticDevice", "MasterHealth", "SendQueue", "Sigma7Client", "Sigma7State", "StreamDecoder",
    "encode_force", "encode_frame", "encode_state", "integrity_rejects", "read_available", "state_payload",
]

#: decoder reject reasons that are only refusals (a jittery link reorders frames without
#: being broken); every other reason counts towards the supervisor's HOLD budget
ORDERING_REJECTS = ("duplicate_sequence", "old_sequence", "stale_timestamp")


def integrity_rejects(rejected: Counter[str]) -> int:
    """The rejects in a decoder's `rejected` that mean a broken stream (not the ordering ones).

    `get`, not `rejected[reason]`: a Counter's missing key goes through a Python-level
    `__missing__`, and this runs every tick per master."""
    if not rejected:
        return 0
    duplicate, old, stale = ORDERING_REJECTS
    get = rejected.get
    return rejected.total() - get(duplicate, 0) - get(old, 0) - get(stale, 0)


@dataclass(slots=True)
class MasterHealth:
    """What the safety supervisor reads of a master each tick.

    A device keeps one instance and refreshes it in place on every `health()` (the
    controller asks 1000 times a second per arm: no allocation); copy it to keep it.
    """

    age: float = math.inf  # s since the newest valid sample arrived (inf: none yet)
    integrity_rejects: int = 0  # decoder rejects that mean a broken stream (cumulative; a reconnect restarts it)


@runtime_checkable
class HapticDevice(Protocol):
    """What the controller needs from a master: the real client and any fake share this."""

    latest: Sigma7State | None

    def poll(self) -> Sigma7State | None: ...

    def age(self) -> float: ...

    def health(self) -> MasterHealth: ...

    def stale(self) -> bool: ...

    def send_force(self, force: np.ndarray, torque: np.ndarray, gripper_force: float) -> bool: ...


class Sigma7Client:
    """One sigma.7 master over TCP. Blocking only in `connect`; everything after is non-blocking.

    With a pre-shared `key` (see `firmware_io.sigma7_auth.load_key`) the link is
    authenticated: `connect` sends this session's HELLO, the first `poll` that holds the
    device's HELLO derives the session keys, and from then on only frames with a valid
    HMAC tag count. Forces are refused (False) until the session is established.
    """

    def __init__(self, host: str, port: int, clock: Clock, watchdog: float = 0.030,
                 key: bytes | None = None) -> None:
        if not (watchdog > 0.0 and math.isfinite(watchdog)):
            raise ValueError(f"watchdog must be a positive number of seconds, got {watchdog!r}")
        self.host, self.port = host, port
        self.clock = clock
        self.watchdog = watchdog
        self.decoder: StreamDecoder[Sigma7State] = StreamDecoder(FrameType.STATE)
        self.latest: Sigma7State | None = None
        self.received_at = -math.inf  # clock.now() when `latest` arrived
        self.connected = False
        self.bytes_received = 0
        self._health = MasterHealth()
        self._sock: socket.socket | None = None
        self._tx: SendQueue | None = None
        self._force_sequence = 0
        self._psk = key
        self._client_nonce = b""
        self._hello_rx: bytearray | None = None  # the device's HELLO while it is awaited
        self._force_key: bytes | None = None

    def connect(self, timeout: float = 2.0) -> None:
        """Open the link (blocking, at setup only), then switch to non-blocking with TCP_NODELAY."""
        if self._sock is not None:
            raise RuntimeError("Sigma7Client is already connected; close() it first")
        sock = socket.create_connection((self.host, self.port), timeout=timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        self._sock, self._tx = sock, SendQueue(sock)
        # A new session restarts the device's sequence numbers: judge it afresh.
        self.decoder = StreamDecoder(FrameType.STATE)
        self._force_key = None
        if self._psk is not None:
            self._client_nonce = new_nonce()
            self._hello_rx = bytearray()
            self._tx.send(encode_hello(self._client_nonce))
        self.connected = True

    def poll(self) -> Sigma7State | None:
        """Drain the socket; the newest valid state if a new one arrived, else None."""
        if self._sock is None or not self.connected:
            return None  # never connected, closed, or lost: the watchdog sees the age grow
        data, still_open = read_available(self._sock)
        self.bytes_received += len(data)
        if not (still_open and self._tx.flush()):
            self.connected = False
        if self._hello_rx is not None:
            data = self._open_session(data)
        states = self.decoder.feed(data) if data else []
        if not states:
            return None
        self.latest = states[-1]
        self.received_at = self.clock.now()
        return self.latest

    def _open_session(self, data: bytes) -> bytes:
        """Take the device's HELLO off the front of the stream; the bytes after it."""
        self._hello_rx += data
        if len(self._hello_rx) < HELLO_SIZE:
            return b""
        server_nonce = decode_hello(bytes(self._hello_rx[:HELLO_SIZE]))
        rest = bytes(self._hello_rx[HELLO_SIZE:])
        self._hello_rx = None
        if server_nonce is None:  # not our protocol, or not authenticated: trust nothing from it
            self.decoder.rejected["bad_hello"] += 1
            self.connected = False
            return b""
        keys = session_keys(self._psk, server_nonce, self._client_nonce)
        self.decoder = StreamDecoder(FrameType.STATE, key=keys.state)
        self._force_key = keys.force
        return rest

    @property
    def authenticated(self) -> bool:
        """True once an authenticated session is established on this connection."""
        return self._force_key is not None

    def age(self) -> float:
        """Seconds on the injected clock since the latest valid state arrived (inf if none yet)."""
        if self.latest is None:
            return math.inf
        return self.clock.now() - self.received_at

    def stale(self) -> bool:
        """True when the latest state is older than the watchdog (or there is none)."""
        return self.age() > self.watchdog

    def health(self) -> MasterHealth:
        """The age of the latest state and the decoder's integrity rejects, refreshed in place."""
        h = self._health
        h.age = math.inf if self.latest is None else self.clock.now() - self.received_at  # age(), once a tick
        h.integrity_rejects = integrity_rejects(self.decoder.rejected)
        return h

    def send_force(self, force: np.ndarray, torque: np.ndarray, gripper_force: float) -> bool:
        """Send one FORCE frame; ValueError (nothing sent) for a non-finite or misshapen value.

        Returns False if the frame could not be queued (link down, peer not reading, or an
        authenticated session not yet established).
        """
        if self._tx is None:
            raise RuntimeError("Sigma7Client.send_force before connect()")
        cmd = ForceCommand(force, torque, gripper_force, self._force_sequence + 1, self.clock.now())
        frame = encode_force(cmd, self._force_key)  # raises ValueError on a non-finite value
        if not self.connected or (self._psk is not None and self._force_key is None):
            return False
        queued = self._tx.send(frame)
        if queued:
            self._force_sequence += 1
        if not self._tx.open:
            self.connected = False
        return queued

    @property
    def bytes_sent(self) -> int:
        return self._tx.bytes_sent if self._tx is not None else 0

    @property
    def force_sequence(self) -> int:
        """Sequence number of the last force frame encoded."""
        return self._force_sequence

    def fileno(self) -> int:
        return self._sock.fileno() if self._sock is not None else -1

    def close(self) -> None:
        """Close the link; counters and `latest` stay for inspection, `connect()` may follow."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._tx is not None:
            self._tx.open = False
        self.connected = False
