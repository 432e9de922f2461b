"""An in-process python-can bus for lock-step runs: `can.Bus(interface="ciac-lockstep", channel=...)`.

python-can's `virtual` interface is the reference in-process bus, but it deep-copies
every message for every receiver and passes it through a locking `queue.Queue`: about
a third of a lock-step millisecond with four joint-bus frames per tick. This bus keeps
the same semantics where the harness relies on them (every other bus on the channel
receives each frame, in order; a bus does not hear its own frames unless asked; a
blocking `recv` waits up to its timeout, on the monotonic clock: only dry runs block) and pays for one
`can.Message` per receiver, built by the compiled `message_copy` (a keyword call of
`can.Message` was most of a frame's cost), and a deque. A `recv` with a frame waiting and no
filters set takes it straight from the deque; anything else goes through python-can's
`BusABC.recv` (filters, timeouts). Timestamps are the sender's (the runner's simulated clock sets
none: nothing here reads the wall clock to stamp a frame).

It registers as a python-can interface through the `can.interface` entry point in
pyproject.toml, so a bench file switches between `virtual`, `ciac-lockstep` and
`socketcan` by configuration only; `tests/test_lockstep_bus.py` runs the same traffic
over `virtual` and this bus and compares.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import can
from can.bus import LOG

from firmware_io._psm_wire import message_copy

_channels: dict[Any, list[LockstepBus]] = {}
_channels_lock = threading.Lock()


class LockstepBus(can.BusABC):
    """One node on an in-process CAN (FD) channel shared by every bus with the same `channel`."""

    def __init__(self, channel: Any = "ciac", receive_own_messages: bool = False, fd: bool = True, **kwargs: Any) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = channel
        self.channel_info = f"lock-step bus channel {channel}"
        self.receive_own_messages = receive_own_messages
        self._can_protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
        self._inbox: deque[can.Message] = deque()
        self._arrived = threading.Event()
        self._waiting = False
        self._open = True
        with _channels_lock:
            self._peers = _channels.setdefault(channel, [])
            self._peers.append(self)

    def _deliver(self, msg: can.Message, from_self: bool) -> None:
        self._inbox.append(message_copy(msg, self.channel_id, not from_self))
        if self._waiting:  # set after the append: a waiter that looked first is woken
            self._arrived.set()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("cannot send on a closed lock-step bus")
        for peer in self._peers:
            if peer is not self or self.receive_own_messages:
                peer._deliver(msg, peer is self)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's `recv`, without its clock reads and calls when the answer is already known."""
        inbox = self._inbox
        if self._open and self._filters is None and (inbox or timeout == 0):
            if not inbox:
                return None
            msg = inbox.popleft()
            if LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):  # python-can's trace, at its cost only when on
                LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
            return msg
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._open:
            raise can.CanOperationError("cannot receive on a closed lock-step bus")
        inbox = self._inbox
        if inbox or timeout == 0:
            return (inbox.popleft() if inbox else None), False
        self._waiting = True  # before looking again, so a frame sent from now on sets the event
        try:
            deadline = None if timeout is None else time.monotonic() + timeout
            while not inbox:
                self._arrived.clear()
                if inbox:
                    break
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None, False
                self._arrived.wait(remaining)
            return inbox.popleft(), False
        finally:
            self._waiting = False

    def shutdown(self) -> None:
        super().shutdown()
        if self._open:
            self._open = False
            with _channels_lock:
                self._peers.remove(self)
                if not self._peers:
                    _channels.pop(self.channel_id, None)
