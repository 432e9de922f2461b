"""An emulated sigma.7 master: a real TCP server on loopback that speaks the link's bytes.

It stands where the lab's Force Dimension SDK bridge stands, so the controller's
`Sigma7Client` runs unchanged. The runner drives it in lock-step (no threads):
`publish(now, state)` encodes a sample and puts its bytes into a `DelayLine` (the link's
latency, jitter, loss, reordering, in simulated time); `pump(now)` writes whatever is due
and collects the force frames the controller sent. `settle` / `settle_forces` then wait
until the kernel has delivered every written byte, which makes a lock-step run bit-for-bit
repeatable without any change to the client. `RealtimeSigma7Service` at the bottom serves
`ciac-harness emulate` dry runs, stepped by emulate's 1 kHz loop on the monotonic clock.
"""
from __future__ import annotations

import collections
import dataclasses
import select
import socket
import struct
import time
from typing import Callable

import numpy as np

from firmware_io._socket_io import queued
from firmware_io.sigma7 import (
    HELLO_SIZE,
    ForceCommand,
    FrameType,
    SendQueue,
    Sigma7Client,
    Sigma7State,
    StreamDecoder,
    encode_frame,
    read_available,
    state_payload,
)
from firmware_io.sigma7_auth import SessionKeys, decode_hello, encode_hello, new_nonce, session_keys
from firmware_io.sigma7_limits import POSITION_LIMIT, beyond_stops
from firmware_io.net import is_loopback
from harness.emulators.latency import DelayLine, LinkImpairment


def at_the_stops(state: Sigma7State) -> tuple[Sigma7State, bool]:
    """`state` with its position held within the device's range (`POSITION_LIMIT` per axis)
    and no velocity along an axis held at its stop; True if anything was held.

    A real sigma.7's handle cannot leave its mechanism's range, so every frame it sends is
    one the decoder accepts. A simulated hand has no such stop (a novice that never clutches
    drifted to 1.00001 m in one study run), so the emulated device applies it here rather
    than send a frame no sigma.7 could.
    """
    if not beyond_stops(state.position):  # the usual frame: no array built
        return state, False
    beyond = np.abs(state.position) > POSITION_LIMIT
    position = np.clip(state.position, -POSITION_LIMIT, POSITION_LIMIT)
    velocity = np.where(beyond, 0.0, state.linear_velocity)
    return dataclasses.replace(state, position=position, linear_velocity=velocity), True


def open_device_session(conn: socket.socket, psk: bytes, timeout: float) -> tuple[bytes, SessionKeys, int]:
    """The device side of the authenticated login: read the controller's HELLO (blocking,
    set-up only), draw the device's nonce and derive the session's keys. Returns (device
    nonce, keys, bytes read); the caller answers with `encode_hello(nonce)`. Without a
    valid HELLO within `timeout` the connection is closed and ConnectionError raised."""
    conn.settimeout(timeout)
    hello = b""
    try:
        while len(hello) < HELLO_SIZE:
            chunk = conn.recv(HELLO_SIZE - len(hello))
            if not chunk:
                break
            hello += chunk
    except OSError:
        pass
    client_nonce = decode_hello(hello)
    if client_nonce is None:
        conn.close()
        raise ConnectionError("the controller did not open an authenticated sigma.7 session "
                              f"(no valid HELLO within {timeout} s); connection closed")
    nonce = new_nonce()
    return nonce, session_keys(psk, nonce, client_nonce), len(hello)


class EmulatedSigma7Server:
    """One emulated master: one listening socket, one controller connection at a time.

    While a controller is connected, `refuse_others()` closes every further connection at
    once and counts it in `refused` (a real master serves one console); the realtime
    service calls it each tick.

    Fault knobs (all off by default), named after what the device does:
    - `stop_stream = True`: the device goes silent (publish sends nothing);
    - `freeze = True`: the device repeats its last frame byte for byte (same sequence);
    - `corrupt_rate = p`: each published frame has, with probability p, one byte XORed
      with a random non-zero value (seeded);
    - `disconnect(reset=False)`: the device closes the connection (or resets it).
    `return_impairment` delays the force frames on their way back (None: delivered at
    the first `pump` after they arrive). `forces` keeps the last `force_history` frames.
    With a pre-shared `key` the link is authenticated (docs/security.md): `accept` reads
    the controller's HELLO, answers with its own, and every frame then carries an HMAC
    tag. Without a key the server binds to a loopback address only.
    """

    def __init__(self, impairment: LinkImpairment | None = None, seed: int = 0,
                 host: str = "127.0.0.1", port: int = 0,
                 return_impairment: LinkImpairment | None = None,
                 force_history: int = 10_000, key: bytes | None = None) -> None:
        if not is_loopback(host) and key is None:
            raise ValueError(f"the sigma.7 emulator refuses to listen on {host!r} without a key: "
                             "an unauthenticated master stream stays on loopback")
        self._psk = key
        self._state_key: bytes | None = None
        self.host, self.port = host, port
        self._seed, self._connections = seed, 0
        self._line: DelayLine[bytes] = DelayLine(impairment or LinkImpairment(), seed, stream=True)
        self._return: DelayLine[ForceCommand] | None = (
            DelayLine(return_impairment, seed + 1, stream=True) if return_impairment is not None else None)
        self._rng = np.random.default_rng([seed, 7])
        self._listener: socket.socket | None = None
        self._conn: socket.socket | None = None
        self._tx: SendQueue | None = None
        self._sequence = 0
        self._last_frame: bytes | None = None
        self.stop_stream = False
        self.freeze = False
        self.corrupt_rate = 0.0
        self.client_connected = False
        self.refused = 0  # connections closed at once because a controller had this master
        self.published = 0  # frames put into the delay line
        self.held_at_stop = 0  # samples whose hand was past the device's range (see `at_the_stops`)
        self.corrupted = 0
        self._sent_before = 0  # bytes handed to the kernel on earlier connections
        self.bytes_received = 0
        self.force_decoder: StreamDecoder[ForceCommand] = StreamDecoder(FrameType.FORCE)
        self.forces: collections.deque[ForceCommand] = collections.deque(maxlen=force_history)
        self.latest_force: ForceCommand | None = None

    @property
    def address(self) -> tuple[str, int]:
        if self._listener is None:
            raise RuntimeError("EmulatedSigma7Server.start() first")
        host, port = self._listener.getsockname()[:2]
        return host, port

    def start(self) -> tuple[str, int]:
        """Listen on (host, port); returns the bound address (port 0 picks a free one)."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, self.port))
        listener.listen(1)
        self._listener = listener
        return self.address

    def accept(self, timeout: float = 2.0) -> None:
        """Take the controller's connection (blocking up to `timeout` s, at setup only)."""
        if self.client_connected:
            raise RuntimeError("the sigma.7 emulator already has a controller connected")
        self._drop_connection()
        listener = self._listener
        if listener is None:
            raise RuntimeError("EmulatedSigma7Server.start() before accept()")
        listener.settimeout(timeout)
        try:
            conn, _ = listener.accept()
        except socket.timeout:
            raise TimeoutError(f"no controller connected to the sigma.7 emulator at "
                               f"{self.address} within {timeout} s") from None
        listener.setblocking(False)  # for refuse_others
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        force_key = self._open_session(conn, timeout) if self._psk is not None else None
        conn.setblocking(False)
        self._conn, self._tx = conn, SendQueue(conn)
        self.force_decoder = StreamDecoder(FrameType.FORCE, key=force_key)  # a new session
        self._last_frame = None
        self.client_connected = True
        if self._psk is not None:
            self._tx.send(encode_hello(self._server_nonce))

    def _open_session(self, conn: socket.socket, timeout: float) -> bytes:
        """The device side of the login (`open_device_session`); returns the FORCE key."""
        self._server_nonce, keys, read = open_device_session(conn, self._psk, timeout)
        self.bytes_received += read
        self._state_key = keys.state
        return keys.force

    def publish(self, now: float, state: Sigma7State) -> None:
        """The device samples `state` at `now`: sequence and device timestamp are assigned here.

        With no controller connected the device sends nothing. A simulated hand pushed past
        the device's range is held at the stop (`at_the_stops`), as the mechanism would.
        """
        if self.stop_stream or not self.client_connected:
            return
        state, stopped = at_the_stops(state)
        self.held_at_stop += stopped
        if self.freeze and self._last_frame is not None:
            frame = self._last_frame
        else:
            self._sequence += 1
            frame = encode_frame(FrameType.STATE, self._sequence, now, state_payload(state),
                                 self._state_key)
            self._last_frame = frame
        if self.corrupt_rate and self._rng.random() < self.corrupt_rate:
            mutable = bytearray(frame)
            mutable[int(self._rng.integers(len(mutable)))] ^= int(self._rng.integers(1, 256))
            frame = bytes(mutable)
            self.corrupted += 1
        self.published += 1
        self._line.push(now, frame)

    @property
    def impairment(self) -> LinkImpairment:
        return self._line.impairment

    def set_impairment(self, impairment: LinkImpairment) -> None:
        """Change what the link does to frames sent from now on (frames in flight keep theirs)."""
        self._line.impairment = impairment

    def pump(self, now: float, read: bool = True) -> None:
        """Write every frame due by `now`; read and decode the force frames that came back.

        `read` False skips the read, for a caller that knows nothing can have come: the
        lock-step rig, which sees both ends (`controller_bytes_unread`, and whether the client
        closed): a system call a tick saved per master, since the controller renders no force."""
        if self._conn is None or self._tx is None:
            return
        for frame in self._line.pop_due(now):
            self._tx.send(frame)
        still_open = self._tx.flush()
        data, readable = read_available(self._conn) if read else (b"", True)
        self.bytes_received += len(data)
        commands = self.force_decoder.feed(data) if data else []
        if self._return is not None:
            for cmd in commands:
                self._return.push(now, cmd)
            commands = self._return.pop_due(now)
        if commands:
            self.forces.extend(commands)
            self.latest_force = commands[-1]
        if not (still_open and readable):
            self.client_connected = False

    def connection_waiting(self) -> bool:
        """Whether a controller waits in the listen backlog (never blocks)."""
        return self._listener is not None and bool(select.select([self._listener], [], [], 0)[0])

    def refuse_others(self) -> None:
        """Close, at once, every connection waiting while a controller has this master.

        Call it after `pump`, which reads the current controller's close first: a controller
        that closes and reconnects is then accepted again, not refused."""
        if not self.client_connected or self._listener is None:
            return
        while True:
            try:
                conn, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            self.refused += 1  # counted before the peer can see the close
            conn.close()

    @property
    def bytes_sent(self) -> int:
        """State bytes handed to the kernel, over every connection so far."""
        return self._sent_before + (self._tx.bytes_sent if self._tx is not None else 0)

    def fileno(self) -> int:
        """The controller connection's descriptor (-1 without one)."""
        return self._conn.fileno() if self._conn is not None else -1

    def disconnect(self, reset: bool = False) -> None:
        """Drop the controller: an orderly close, or a TCP reset with `reset=True`."""
        if self._conn is not None and reset:
            self._conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self._drop_connection()

    def _drop_connection(self) -> None:
        if self._conn is None or self._tx is None:
            return
        self._conn.close()
        self._sent_before += self._tx.bytes_sent
        self._conn, self._tx = None, None
        self._connections += 1  # frames in flight die with the connection:
        self._line = DelayLine(self._line.impairment, self._seed + self._connections, stream=True)
        self.client_connected = False

    def close(self) -> None:
        self._drop_connection()
        if self._listener is not None:
            self._listener.close()
            self._listener = None


def _wait_delivered(fd: int, written: int, read_so_far: Callable[[], int], timeout: float) -> None:
    # A transport safety net, not scenario time: the outcome never depends on this deadline.
    deadline = time.monotonic() + timeout
    while fd >= 0 and read_so_far() + queued(fd) < written:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError(f"loopback did not deliver {written - read_so_far()} bytes "
                               f"within {timeout} s")
        select.select([fd], [], [], remaining)


def settle(client: Sigma7Client, server: EmulatedSigma7Server, timeout: float = 1.0) -> None:
    """Block until every state byte the server wrote is readable by (or read by) the client."""
    if client.bytes_received == server.bytes_sent:
        return  # nothing in flight: no syscall
    _wait_delivered(client.fileno(), server.bytes_sent, lambda: client.bytes_received, timeout)


def controller_bytes_unread(client: Sigma7Client, server: EmulatedSigma7Server) -> bool:
    """Whether the controller's client wrote bytes the master has not read yet (the two ends'
    byte counts: no system call). In lock-step the master need not read its link otherwise,
    unless the client closed it (`Rig.tick`)."""
    return server.bytes_received != client.bytes_sent


def settle_forces(client: Sigma7Client, server: EmulatedSigma7Server, timeout: float = 1.0) -> None:
    """Block until every force byte the client wrote is readable by (or read by) the server."""
    if not controller_bytes_unread(client, server):
        return
    _wait_delivered(server.fileno(), client.bytes_sent, lambda: server.bytes_received, timeout)


class RealtimeSigma7Service:
    """Dry runs only (`ciac-harness emulate`): streams `hand(now)` once per call of `tick`.

    The lock-step server, accepting a new controller whenever the previous one leaves and
    refusing any other meanwhile. The caller's 1 kHz loop calls `tick(now)` on the
    monotonic clock (`harness.emulate` steps both masters beside the PSMs; a thread of the
    service's own waited for the GIL while the physics stepped). Never use it in a scenario.
    """

    #: s a connecting controller's login may take (the one blocking step, once a session)
    LOGIN_TIMEOUT = 1.0

    def __init__(self, hand: Callable[[float], Sigma7State], impairment: LinkImpairment | None = None,
                 port: int = 0, seed: int = 0, key: bytes | None = None) -> None:
        self.hand = hand
        self.server = EmulatedSigma7Server(impairment, seed, port=port, key=key)

    def start(self) -> tuple[str, int]:
        return self.server.start()

    def stop(self) -> None:
        self.server.close()

    def tick(self, now: float) -> None:
        """Take a waiting controller, or stream the hand's state at `now` and pump the link."""
        server = self.server
        if not server.client_connected:
            if not server.connection_waiting():
                return
            try:
                server.accept(timeout=self.LOGIN_TIMEOUT)
            except (TimeoutError, ConnectionError):  # gone again, or not a keyed controller
                return
        server.publish(now, self.hand(now))
        server.pump(now)
        server.refuse_others()
