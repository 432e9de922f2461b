"""Faults in the bytes the emulated sigma.7 writes to its TCP socket.

`WireTap` stands in for the emulator's send queue (the last thing before the kernel),
so every STATE frame the device emits passes through a `FrameMutation` on its way to
the controller's real `Sigma7Client` over real loopback TCP. A mutation sees whole
frames as the device wrote them (after the link's delay) and returns the byte chunks
that go on the wire instead: nothing, the frame broken, several frames, or the frame
rewritten with a valid CRC (a device that reports a wrong but well-formed sample).
Frames are built with the link's own encoder (`encode_frame`), never by hand.
"""
from __future__ import annotations

import collections
import math
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from firmware_io.socket_io import SendQueue
from firmware_io.sigma7_frames import HEADER, STATE_PAYLOAD, FrameType, encode_frame

#: what a mutation returns for one frame: the chunks written in its place, now
Chunks = list[bytes]


def parse_state(frame: bytes) -> tuple[int, float, list]:
    """(sequence, device timestamp, the 21 payload values) of a well-formed STATE frame."""
    _, _, _, _, seq, ts = HEADER.unpack_from(frame)
    return seq, ts, list(STATE_PAYLOAD.unpack_from(frame, HEADER.size))


def build_state(seq: int, ts: float, values: list) -> bytes:
    """A STATE frame with a valid CRC, whatever the values (NaN, a skewed rotation)."""
    return encode_frame(FrameType.STATE, seq, ts, STATE_PAYLOAD.pack(*values))


class FrameMutation:
    """One kind of damage; `count` frames from the first one written at or after `start`
    (None: every frame until `stop`). Subclasses implement `apply`."""

    def __init__(self, start: float, count: int | None = 1, stop: float = math.inf) -> None:
        self.start, self.count, self.stop = start, count, stop
        self.touched = 0
        self.first_at: float | None = None  # when the first damaged frame went on the wire
        self.sequences: list[int] = []  # device sequence numbers of the frames touched

    def active(self, now: float) -> bool:
        return self.start <= now < self.stop and (self.count is None or self.touched < self.count)

    def __call__(self, now: float, frame: bytes) -> Chunks:
        if not self.active(now):
            return self.passthrough(now, frame)
        self.touched += 1
        if self.first_at is None:
            self.first_at = now
        self.sequences.append(HEADER.unpack_from(frame)[4])
        return self.apply(now, frame)

    def passthrough(self, now: float, frame: bytes) -> Chunks:
        return [frame]

    def apply(self, now: float, frame: bytes) -> Chunks:
        raise NotImplementedError

    def pending(self, now: float) -> Chunks:
        """Bytes held back from an earlier tick that go out now (split frames)."""
        return []


class Silence(FrameMutation):
    def apply(self, now: float, frame: bytes) -> Chunks:
        return []


class BadMagic(FrameMutation):
    def apply(self, now: float, frame: bytes) -> Chunks:
        return [b"XY" + frame[2:]]


class BadLength(FrameMutation):
    def apply(self, now: float, frame: bytes) -> Chunks:
        magic, version, ftype, length, seq, ts = HEADER.unpack_from(frame)
        return [HEADER.pack(magic, version, ftype, length + 8, seq, ts) + frame[HEADER.size:]]


class BadCrc(FrameMutation):
    """One payload bit flipped, the CRC left as it was."""

    def apply(self, now: float, frame: bytes) -> Chunks:
        damaged = bytearray(frame)
        damaged[HEADER.size] ^= 0x01
        return [bytes(damaged)]


class Duplicate(FrameMutation):
    def apply(self, now: float, frame: bytes) -> Chunks:
        return [frame, frame]


class Replay(FrameMutation):
    """The frame sent `age` s earlier is sent again after the current one."""

    def __init__(self, start: float, count: int | None = 1, age: float = 0.1) -> None:
        super().__init__(start, count)
        self.age = age
        self._history: collections.deque[tuple[float, bytes]] = collections.deque()

    def passthrough(self, now: float, frame: bytes) -> Chunks:
        self._history.append((now, frame))
        while self._history and self._history[0][0] < now - 2 * self.age:
            self._history.popleft()
        return [frame]

    def apply(self, now: float, frame: bytes) -> Chunks:
        old = next((f for t, f in self._history if t >= now - self.age), None)
        self.passthrough(now, frame)
        return [frame] if old is None else [frame, old]


class _HoldOne(FrameMutation):
    """Frame k is held back and goes out with frame k+1, as `release` puts them."""

    def __init__(self, start: float, count: int | None = 1) -> None:
        super().__init__(start, count)
        self._held: bytes | None = None

    def __call__(self, now: float, frame: bytes) -> Chunks:
        if self._held is not None:
            held, self._held = self._held, None
            return self.release(held, frame)
        return super().__call__(now, frame)

    def apply(self, now: float, frame: bytes) -> Chunks:
        self._held = frame
        return []

    def release(self, held: bytes, frame: bytes) -> Chunks:
        raise NotImplementedError


class Reorder(_HoldOne):
    """Frame k is held and written after frame k+1."""

    def release(self, held: bytes, frame: bytes) -> Chunks:
        return [frame, held]


class StaleTimestamp(FrameMutation):
    """A new sequence number with a device timestamp `age` s older than the last one."""

    def __init__(self, start: float, count: int | None = 1, age: float = 0.2) -> None:
        super().__init__(start, count)
        self.age = age

    def apply(self, now: float, frame: bytes) -> Chunks:
        seq, ts, values = parse_state(frame)
        return [build_state(seq, ts - self.age, values)]


class NonFinite(FrameMutation):
    def apply(self, now: float, frame: bytes) -> Chunks:
        seq, ts, values = parse_state(frame)
        values[0] = math.nan
        return [build_state(seq, ts, values)]


class BadRotation(FrameMutation):
    """The rotation scaled by 1.05: well-formed bytes, no longer orthonormal."""

    def apply(self, now: float, frame: bytes) -> Chunks:
        seq, ts, values = parse_state(frame)
        values[3:12] = [1.05 * v for v in values[3:12]]
        return [build_state(seq, ts, values)]


class Split(FrameMutation):
    """The frame written in two reads: `head` bytes now, the rest on the next tick."""

    def __init__(self, start: float, count: int | None = 1, head: int = 17) -> None:
        super().__init__(start, count)
        self.head = head
        self._rest: bytes | None = None

    def apply(self, now: float, frame: bytes) -> Chunks:
        self._rest = frame[self.head:]
        return [frame[:self.head]]

    def pending(self, now: float) -> Chunks:
        rest, self._rest = self._rest, None
        return [] if rest is None else [rest]


class Merge(_HoldOne):
    """Frame k held and written in the same send as frame k+1 (one read holds both)."""

    def release(self, held: bytes, frame: bytes) -> Chunks:
        return [held + frame]


class QueueSwing(FrameMutation):
    """TCP's jitter: a queue that builds and drains. Each frame is held `swing` * phase s,
    the phase rising from 0 to 1 over every `period` s; when it falls back to 0 the queue
    drains at once. Frames leave in order (TCP never reorders), so the newest sample's
    delay swings by `swing` while its arrivals never pause for longer than a tick or so."""

    def __init__(self, start: float, swing: float, period: float, stop: float = math.inf) -> None:
        super().__init__(start, None, stop)
        self.swing, self.period = swing, period
        self._queue: collections.deque[tuple[float, bytes]] = collections.deque()

    def apply(self, now: float, frame: bytes) -> Chunks:
        phase = ((now - self.start) % self.period) / self.period
        self._queue.append((now + self.swing * phase, frame))
        return self.pending(now)

    def passthrough(self, now: float, frame: bytes) -> Chunks:
        self._queue.append((now, frame))  # behind what is still queued, never before it
        return self.pending(now)

    def pending(self, now: float) -> Chunks:
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(self._queue.popleft()[1])
        return [b"".join(out)] if out else []


class Rewrite(FrameMutation):
    """The device reports a displaced pose: position + offset(t), rotation R(t) @ R.

    `offset(t)` and `rotvec(t)` take the time since the first rewritten frame; a step
    is a pose jump, a ramp an operator driving the tool somewhere it must not go.
    """

    def __init__(self, start: float, offset: Callable[[float], np.ndarray],
                 rotvec: Callable[[float], np.ndarray] | None = None) -> None:
        super().__init__(start, count=None)
        self.offset, self.rotvec = offset, rotvec

    def apply(self, now: float, frame: bytes) -> Chunks:
        seq, ts, values = parse_state(frame)
        elapsed = now - (self.first_at if self.first_at is not None else now)
        values[0:3] = (np.asarray(values[0:3]) + self.offset(elapsed)).tolist()
        if self.rotvec is not None:
            R = Rotation.from_rotvec(self.rotvec(elapsed)).as_matrix() @ np.reshape(values[3:12], (3, 3))
            values[3:12] = R.ravel().tolist()
        return [build_state(seq, ts, values)]


class WireTap:
    """The emulator's `SendQueue` with a mutation in front; same interface (send, flush,
    bytes_sent, open), so the emulator and `settle` do not know it is there."""

    def __init__(self, inner: SendQueue, mutation: FrameMutation) -> None:
        self.inner, self.mutation = inner, mutation
        self.now = 0.0

    def tick(self, now: float) -> None:
        """Called before the emulator's pump: the time, and what was held back for now."""
        self.now = now
        for chunk in self.mutation.pending(now):
            self.inner.send(chunk)

    def send(self, frame: bytes) -> bool:
        sent = True
        for chunk in self.mutation(self.now, frame):
            sent = self.inner.send(chunk) and sent
        return sent

    def flush(self) -> bool:
        return self.inner.flush()

    @property
    def bytes_sent(self) -> int:
        return self.inner.bytes_sent

    @property
    def open(self) -> bool:
        return self.inner.open

    def __len__(self) -> int:
        return len(self.inner)

