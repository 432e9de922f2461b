"""Reading a python-can bus until it is empty, without blocking: both ends of the PSM bus do it.

The controller's `PsmClient.poll` and the emulated PSM firmware both take every frame that
has arrived since their last cycle, count CAN error frames and hand each decoded frame on;
they differ only in what a frame means to them. A failing `recv` (socketcand's TCP link
broken) raises to the caller, after the frames before it were handed on.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, TypeVar

import can

F = TypeVar("F")


class ErrorFrameCount(Protocol):
    """Whoever drains a bus counts the CAN error frames on it here."""

    bus_errors: int


def drain(bus: can.BusABC, decode: Callable[[can.Message], F | None], on_frame: Callable[[can.Message, F, float], None],
          now: float, counts: ErrorFrameCount) -> None:
    """`on_frame(msg, decode(msg), now)` for every frame pending on `bus` that decodes to
    something (None: not for this node); an error frame only adds one to `counts.bus_errors`."""
    recv = bus.recv
    while (msg := recv(timeout=0)) is not None:
        if msg.is_error_frame:
            counts.bus_errors += 1
            continue
        frame = decode(msg)
        if frame is not None:
            on_frame(msg, frame, now)
