"""The oracle of the bus fuzz: what a PSM frame decodes to, and what the client then holds.

Written from psm.dbc's layout (frame ids 0x100 * arm + offset, little-endian fields,
float32 joints after a u16 sequence) with `struct` alone, independently of
`firmware_io.psm_codec`, so that the fuzz compares two implementations of the spec.
`ClientModel` applies `PsmClient`'s documented rules on top: a STATE is fresh only if
its sequence is newer, a heartbeat with an unchanged counter and state is a frozen PSM,
a BOOT heartbeat voids the joint state, a FAULT frame sets the arm in FAULT.
"""
from __future__ import annotations

import math
import struct
from collections import Counter
from typing import Any

import can

BUS_JOINTS = 7  # six arm joints and the jaw
_F32 = struct.Struct("<f")

#: frame-id offset within an arm's 0x100 block -> (kind, data length), as psm.dbc has them
LAYOUT: dict[int, tuple[str, int]] = {
    0x00: ("CommandFrame", 8),
    0x01: ("FaultFrame", 8),
    0x10: ("SetpointFrame", 32),
    0x20: ("StateFrame", 64),
    0x30: ("HeartbeatFrame", 8),
}
ROBOT_STATES = ("BOOT", "DISABLED", "ENABLED", "FAULT")
COMMANDS = {1: "ENABLE", 2: "DISABLE", 3: "ESTOP"}
FAULT_CODES = {1: "TRACKING_ERROR", 2: "JOINT_LIMIT", 3: "WATCHDOG", 4: "POWER", 5: "BAD_SETPOINT", 6: "ESTOP"}


def reference_decode(arm: int, msg: can.Message) -> tuple[Any, ...] | str | None:
    """What decoding `msg` must give, from the byte layout alone: a tuple (kind, fields...),
    None for another arm's (known) frame, or the reject reason."""
    block, offset = divmod(msg.arbitration_id, 0x100)
    known = block in (1, 2) and offset in LAYOUT and not msg.is_extended_id
    if not known or block != arm:
        return None if known else "unknown_id"
    if msg.is_remote_frame:
        return "remote_frame"
    kind, length = LAYOUT[offset]
    data = bytes(msg.data)
    if len(data) != length:
        return "bad_length"
    if kind in ("StateFrame", "SetpointFrame"):
        count = 14 if kind == "StateFrame" else 7
        values = struct.unpack_from(f"<H{count}f", data)
        if not all(map(math.isfinite, values[1:])):
            return "non_finite"
        if kind == "SetpointFrame":
            return kind, values[0], values[1:]
        return kind, values[0], values[1:8], values[8:15]
    if kind == "HeartbeatFrame":
        return "bad_enum" if data[1] >= len(ROBOT_STATES) else (kind, data[0], ROBOT_STATES[data[1]])
    if kind == "CommandFrame":
        sequence = struct.unpack_from("<H", data)[0]
        return "bad_enum" if data[2] not in COMMANDS else (kind, sequence, COMMANDS[data[2]])
    value = _F32.unpack_from(data, 2)[0]
    return (kind, FAULT_CODES.get(data[0], f"UNKNOWN_{data[0]}"), data[1] if data[1] < BUS_JOINTS else None,
            value if math.isfinite(value) else None)


def as_tuple(frame: Any) -> tuple[Any, ...] | str | None:
    """A decoded frame in `reference_decode`'s form (reasons and None pass through)."""
    if frame is None or isinstance(frame, str):
        return frame
    return (type(frame).__name__, *frame)


class ClientModel:
    """What `PsmClient` must hold after a sequence of frames, by its documented rules."""

    def __init__(self, arm: int) -> None:
        self.arm = arm
        self.rejected: Counter[str] = Counter()
        self.bus_errors = 0
        self.state: tuple[Any, ...] | None = None
        self.state_time = -math.inf
        self.counter: int | None = None
        self.robot_state: str | None = None
        self.heartbeat_time = -math.inf
        self.fault: tuple[Any, ...] | None = None

    def feed(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame:
            self.bus_errors += 1
            return
        out = reference_decode(self.arm, msg)
        if out is None:
            return
        if isinstance(out, str):
            self.rejected[out] += 1
        elif out[0] == "StateFrame":
            if self.state is not None and not 0 < (out[1] - self.state[1]) % 65536 < 32768:
                self.rejected["stale_sequence"] += 1
            else:
                self.state, self.state_time = out, now
        elif out[0] == "HeartbeatFrame":
            if out[1] == self.counter and out[2] == self.robot_state:
                self.rejected["stale_heartbeat"] += 1
                return
            if out[2] == "BOOT":
                self.state = None
            self.counter, self.robot_state, self.heartbeat_time = out[1], out[2], now
        elif out[0] == "FaultFrame":
            self.fault, self.robot_state = out[1:], "FAULT"
        else:
            self.rejected["unexpected_frame"] += 1
