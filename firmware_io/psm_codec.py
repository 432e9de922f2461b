"""Encode and decode the PSM joint-bus frames that firmware_io/psm.dbc describes.

The DBC file is the specification: cantools parses it and `firmware_io.dbc_layout`
compiles each message's packing from cantools' signal definitions, so the client and
the PSM emulator (and a lab firmware built from the same DBC) cannot disagree on a
layout. Each arm's frames sit at 0x100 * arm + offset, so one shared bus also works.
Every signal has scale 1 and offset 0; the codec wraps counters, and the compiled layouts
check finiteness (SETPOINT, STATE) and look up the enum names (VAL_ tables).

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

from firmware_io.dbc_layout import compile_layout, signal_names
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


#: the signals of each message kind, in the order its layout packs them (start bit)
_SIGNALS: dict[str, tuple[str, ...]] = {
    "COMMAND": ("sequence", "command"),
    "FAULT": ("code", "joint", "value"),
    "SETPOINT": ("sequence", *BUS_JOINTS),
    "STATE": ("sequence", *(f"position_{j}" for j in BUS_JOINTS), *(f"velocity_{j}" for j in BUS_JOINTS)),
    "HEARTBEAT": ("counter", "state"),
}
_KINDS = tuple(_SIGNALS)
#: how the 1 kHz kinds decode: their frame tuple's fields (0: a value, n: a tuple of n);
#: their floats must be finite. The others decode flat, and FAULT is finished in Python.
_SHAPES = {"SETPOINT": (0, len(BUS_JOINTS)), "STATE": (0, len(BUS_JOINTS), len(BUS_JOINTS))}
#: the enum signals the layout itself names (FAULT's code is named in Python: an unknown
#: code still makes a fault frame, not a "bad_enum")
_ENUMS = {"COMMAND": "command", "HEARTBEAT": "state"}


class PsmCodec:
    """The frames of one arm (1 or 2): build can.Messages and decode received ones."""

    def __init__(self, arm: int) -> None:
        if arm not in (1, 2):
            raise ValueError(f"arm must be 1 or 2, got {arm!r}")
        self.arm = arm
        db = load_database()
        prefix = f"PSM{arm}_"
        messages = {kind: db.get_message_by_name(prefix + kind) for kind in _KINDS}
        for kind, message in messages.items():
            if signal_names(message) != _SIGNALS[kind]:
                raise ValueError(f"psm.dbc {prefix}{kind} has signals {signal_names(message)}, expected {_SIGNALS[kind]}")
        self._command_names = self._choices(messages["COMMAND"], "command")
        self._fault_names = self._choices(messages["FAULT"], "code")
        self._fault_values = {v: k for k, v in self._fault_names.items()}
        self._state_names = self._choices(messages["HEARTBEAT"], "state")
        frames = {"COMMAND": CommandFrame, "SETPOINT": SetpointFrame, "STATE": StateFrame, "HEARTBEAT": HeartbeatFrame}
        names = {"COMMAND": self._command_names, "HEARTBEAT": self._state_names}
        self._layouts = {
            kind: compile_layout(
                message, shape=_SHAPES.get(kind), finite=kind in _SHAPES, frame=frames.get(kind),
                enums={_ENUMS[kind]: names[kind]} if kind in _ENUMS else None,
            )
            for kind, message in messages.items()
        }
        self.command_id = messages["COMMAND"].frame_id
        self.fault_id = messages["FAULT"].frame_id
        self.setpoint_id = messages["SETPOINT"].frame_id
        self.state_id = messages["STATE"].frame_id
        self.heartbeat_id = messages["HEARTBEAT"].frame_id
        self._layout_of = {message.frame_id: self._layouts[kind] for kind, message in messages.items()}
        self._fault_layout = self._layouts["FAULT"]
        self._known_ids = frozenset(m.frame_id for m in db.messages)
        self.setpoint_message = self._layouts["SETPOINT"].message
        self.state_message = self._layouts["STATE"].message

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
    # `setpoint_message(sequence, position)` and `state_message(sequence, position,
    # velocity)` are the compiled layouts' own builders (the 1 kHz frames): the same as
    # `setpoint` and `state` for a sequence already in 0-65535.
    def setpoint(self, sequence: int, position: Sequence[float]) -> can.Message:
        """SETPOINT with 7 values (joints then jaw); the caller has checked them."""
        return self.setpoint_message(sequence & 0xFFFF, position)

    def state(self, sequence: int, position: Sequence[float], velocity: Sequence[float]) -> can.Message:
        """STATE with 7 positions and 7 velocities (joints then jaw)."""
        return self.state_message(sequence & 0xFFFF, position, velocity)

    def heartbeat(self, counter: int, state: str) -> can.Message:
        return self._layouts["HEARTBEAT"].message(counter & 0xFF, state)

    def command(self, sequence: int, command: str) -> can.Message:
        return self._layouts["COMMAND"].message(sequence & 0xFFFF, command)

    def fault(self, code: str, joint: int | None = None, value: float | None = None) -> can.Message:
        return self._fault_layout.message(
            self._fault_values[code], NO_JOINT if joint is None else joint, 0.0 if value is None else value
        )

    # --- decoding -------------------------------------------------------------------
    def decode(self, msg: can.Message) -> Frame | str | None:
        """The frame in `msg`, None if it belongs to another arm, or a reject reason."""
        if msg.is_error_frame:  # its id field is an error class, not a frame id
            return "error_frame"
        frame_id = msg.arbitration_id
        layout = self._layout_of.get(frame_id)
        if layout is None or msg.is_extended_id:
            return None if frame_id in self._known_ids and not msg.is_extended_id else "unknown_id"
        if msg.is_remote_frame:
            return "remote_frame"
        try:
            frame = layout.decode(msg.data)  # the frame, or bad_length / non_finite / bad_enum
        except Exception:  # data that is not bytes: any failure to unpack is a bad frame
            return "decode_error"
        return self._fault_frame(frame) if layout is self._fault_layout and frame.__class__ is tuple else frame

    def _fault_frame(self, values: tuple[int, int, float]) -> FaultFrame:
        # A fault is authoritative even when its details are garbled: keep it, drop the detail.
        code, joint, value = values
        return FaultFrame(
            self._fault_names.get(code, f"UNKNOWN_{code}"),
            joint if joint < len(BUS_JOINTS) else None,
            value if math.isfinite(value) else None,
        )
