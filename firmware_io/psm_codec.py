"""Encode and decode the PSM joint-bus frames that firmware_io/psm.dbc describes.

The DBC file is the specification: cantools parses it and `firmware_io.dbc_layout`
compiles each message's packing from cantools' signal definitions, so the client and
the PSM emulator (and a lab firmware built from the same DBC) cannot disagree on a
layout. Each arm's frames sit at 0x100 * arm + offset, so one shared bus also works.
Every signal has scale 1 and offset 0; the codec wraps counters, checks finiteness and
looks up the enum names (VAL_ tables) itself.

`decode` never raises: it returns a frame tuple, None for a frame that is not this
arm's business, or a short reason string that callers count.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from typing import NamedTuple

import can
import cantools

from firmware_io.dbc_layout import compile_layout
from firmware_io.psm_limits import JOINT_NAMES

#: The seven bus joints: the six arm joints, then the jaw.
BUS_JOINTS: tuple[str, ...] = (*JOINT_NAMES, "jaw")
NO_JOINT = 255


class SetpointFrame(NamedTuple):
    sequence: int
    position: tuple[float, ...]  # 7 values: joints then jaw


class StateFrame(NamedTuple):
    sequence: int
    position: tuple[float, ...]  # 7 values: joints then jaw
    velocity: tuple[float, ...]  # 7 values


class HeartbeatFrame(NamedTuple):
    counter: int
    state: str  # BOOT, DISABLED, ENABLED or FAULT


class CommandFrame(NamedTuple):
    sequence: int
    command: str  # ENABLE, DISABLE or ESTOP


class FaultFrame(NamedTuple):
    code: str  # a VAL_ name of psm.dbc, or UNKNOWN_<n>
    joint: int | None  # 0-6 into BUS_JOINTS, None if the fault names no joint
    value: float | None  # offending magnitude, None if absent or not finite


Frame = SetpointFrame | StateFrame | HeartbeatFrame | CommandFrame | FaultFrame


@lru_cache(maxsize=1)
def load_database() -> cantools.database.can.Database:
    """The parsed psm.dbc shipped inside the package (parsed once per process)."""
    with resources.as_file(resources.files("firmware_io") / "psm.dbc") as path:
        return cantools.database.load_file(str(path))


#: the signals of each message kind, in the order `MessageLayout` packs them (start bit)
_SIGNALS: dict[str, tuple[str, ...]] = {
    "COMMAND": ("sequence", "command"),
    "FAULT": ("code", "joint", "value"),
    "SETPOINT": ("sequence", *BUS_JOINTS),
    "STATE": ("sequence", *(f"position_{j}" for j in BUS_JOINTS), *(f"velocity_{j}" for j in BUS_JOINTS)),
    "HEARTBEAT": ("counter", "state"),
}
_KINDS = tuple(_SIGNALS)


def _finite(values: tuple[float, ...]) -> bool:
    # One sum instead of a call per value: NaN or +-inf anywhere makes s - s NaN.
    # float32 values cannot overflow a float64 sum of 14 terms.
    s = sum(values)
    return s - s == 0.0


class PsmCodec:
    """The frames of one arm (1 or 2): build can.Messages and decode received ones."""

    def __init__(self, arm: int) -> None:
        if arm not in (1, 2):
            raise ValueError(f"arm must be 1 or 2, got {arm!r}")
        self.arm = arm
        db = load_database()
        prefix = f"PSM{arm}_"
        messages = {kind: db.get_message_by_name(prefix + kind) for kind in _KINDS}
        self._layouts = {kind: compile_layout(message) for kind, message in messages.items()}
        for kind, layout in self._layouts.items():
            if layout.signal_names != _SIGNALS[kind]:
                raise ValueError(f"psm.dbc {prefix}{kind} has signals {layout.signal_names}, expected {_SIGNALS[kind]}")
        self.command_id = messages["COMMAND"].frame_id
        self.fault_id = messages["FAULT"].frame_id
        self.setpoint_id = messages["SETPOINT"].frame_id
        self.state_id = messages["STATE"].frame_id
        self.heartbeat_id = messages["HEARTBEAT"].frame_id
        self._kind_of = {message.frame_id: kind for kind, message in messages.items()}
        self._known_ids = frozenset(m.frame_id for m in db.messages)
        self._command_names = self._choices(messages["COMMAND"], "command")
        self._command_values = {v: k for k, v in self._command_names.items()}
        self._fault_names = self._choices(messages["FAULT"], "code")
        self._fault_values = {v: k for k, v in self._fault_names.items()}
        self._state_names = self._choices(messages["HEARTBEAT"], "state")
        self._state_values = {v: k for k, v in self._state_names.items()}
        self._pack_setpoint = self._layouts["SETPOINT"].pack
        self._pack_state = self._layouts["STATE"].pack

    @staticmethod
    def _choices(message: cantools.database.can.Message, signal: str) -> dict[int, str]:
        return {int(k): str(v) for k, v in message.get_signal_by_name(signal).choices.items()}

    @property
    def robot_states(self) -> tuple[str, ...]:
        return tuple(self._state_names.values())

    @property
    def fault_codes(self) -> tuple[str, ...]:
        return tuple(self._fault_names.values())

    # --- encoding -------------------------------------------------------------------
    def _frame(self, frame_id: int, data: bytes) -> can.Message:
        return can.Message(arbitration_id=frame_id, data=data, is_fd=True, bitrate_switch=True, is_extended_id=False)

    def setpoint(self, sequence: int, position: Sequence[float]) -> can.Message:
        """SETPOINT with 7 values (joints then jaw); the caller has checked them."""
        if len(position) != len(BUS_JOINTS):
            raise ValueError(f"a setpoint has {len(BUS_JOINTS)} values, got {len(position)}")
        return self._frame(self.setpoint_id, self._pack_setpoint((sequence & 0xFFFF, *position)))

    def state(self, sequence: int, position: Sequence[float], velocity: Sequence[float]) -> can.Message:
        """STATE with 7 positions and 7 velocities (joints then jaw)."""
        if len(position) != len(BUS_JOINTS) or len(velocity) != len(BUS_JOINTS):
            raise ValueError(f"a state has {len(BUS_JOINTS)} positions and velocities")
        return self._frame(self.state_id, self._pack_state((sequence & 0xFFFF, *position, *velocity)))

    def heartbeat(self, counter: int, state: str) -> can.Message:
        data = self._layouts["HEARTBEAT"].pack((counter & 0xFF, self._state_values[state]))
        return self._frame(self.heartbeat_id, data)

    def command(self, sequence: int, command: str) -> can.Message:
        data = self._layouts["COMMAND"].pack((sequence & 0xFFFF, self._command_values[command]))
        return self._frame(self.command_id, data)

    def fault(self, code: str, joint: int | None = None, value: float | None = None) -> can.Message:
        data = self._layouts["FAULT"].pack(
            (self._fault_values[code], NO_JOINT if joint is None else joint, 0.0 if value is None else value)
        )
        return self._frame(self.fault_id, data)

    # --- decoding -------------------------------------------------------------------
    def decode(self, msg: can.Message) -> Frame | str | None:
        """The frame in `msg`, None if it belongs to another arm, or a reject reason."""
        if msg.is_error_frame:  # its id field is an error class, not a frame id
            return "error_frame"
        frame_id = msg.arbitration_id
        kind = self._kind_of.get(frame_id)
        if kind is None or msg.is_extended_id:
            return None if frame_id in self._known_ids and not msg.is_extended_id else "unknown_id"
        if msg.is_remote_frame:
            return "remote_frame"
        layout = self._layouts[kind]
        data = msg.data
        if len(data) != layout.length:
            return "bad_length"
        try:
            values = layout.unpack(data)
        except Exception:  # struct or cantools: any failure to unpack is a bad frame
            return "decode_error"
        if kind == "STATE":
            position, velocity = values[1:8], values[8:15]
            if not (_finite(position) and _finite(velocity)):
                return "non_finite"
            return StateFrame(values[0], position, velocity)
        if kind == "SETPOINT":
            position = values[1:8]
            if not _finite(position):
                return "non_finite"
            return SetpointFrame(values[0], position)
        if kind == "HEARTBEAT":
            state = self._state_names.get(values[1])
            return "bad_enum" if state is None else HeartbeatFrame(values[0], state)
        if kind == "COMMAND":
            command = self._command_names.get(values[1])
            return "bad_enum" if command is None else CommandFrame(values[0], command)
        # A fault is authoritative even when its details are garbled: keep it, drop the detail.
        code, joint, value = values
        return FaultFrame(
            self._fault_names.get(code, f"UNKNOWN_{code}"),
            joint if joint < len(BUS_JOINTS) else None,
            float(value) if math.isfinite(value) else None,
        )
