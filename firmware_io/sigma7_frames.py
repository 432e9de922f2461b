"""sigma.7 link frames: the typed messages, their byte layout and a stream decoder.

The device side (the emulator here, a bridge beside the Force Dimension SDK in the lab)
streams STATE frames at 1 kHz over TCP; the controller answers with FORCE frames. TCP is
a byte stream, so frames arrive split or merged across reads, and a bridge bug or a
corrupted buffer can put anything on the wire. `StreamDecoder` therefore treats every byte
as untrusted: it never raises, never returns a non-finite number or one outside what a
sigma.7 can render or report (`firmware_io.sigma7_limits`), and counts what it refuses by
reason so that the safety supervisor can act on repeated errors. The layout is
documented byte for byte in docs/protocols.md ("sigma.7 link").

The codec runs at 1 kHz per master on both ends of every link, so it is C
(`firmware_io/_sigma7_wire.c`, issue 18) and only C: this module declares the types and
the layout (the structs below are for tests and fault injection, which build frames by
hand) and re-exports the C functions.
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, fields

import numpy as np

from firmware_io import _sigma7_wire as _wire
from firmware_io.sigma7_limits import FORCE_REASONS, STATE_REASONS

MAGIC = b"S7"
VERSION = 1
AUTH_FLAG = 0x80
TAG_SIZE = 32  # HMAC-SHA256
ORTHONORMAL_TOL = 1e-6  # Frobenius norm of R^T R - I a rotation may have

HEADER = struct.Struct("<2sBBHId")  # magic, version, type, payload length, sequence, timestamp
CRC = struct.Struct("<I")
STATE_PAYLOAD = struct.Struct("<20dI")
FORCE_PAYLOAD = struct.Struct("<7d")
NONCE_SIZE = 16
MAX_FRAME = HEADER.size + STATE_PAYLOAD.size + TAG_SIZE + CRC.size
HELLO_SIZE = HEADER.size + NONCE_SIZE + CRC.size


class FrameType(enum.IntEnum):
    """The type byte. AUTH_* are STATE/FORCE with AUTH_FLAG set: an HMAC tag follows the payload."""

    STATE = 1
    FORCE = 2
    HELLO = 3  # session nonce, sent once by each side when the link is authenticated
    AUTH_STATE = STATE | AUTH_FLAG
    AUTH_FORCE = FORCE | AUTH_FLAG


class Buttons(enum.IntFlag):
    """dhdGetButtonMask, remapped by the bridge to these four bits; the other 28 bits are zero."""

    GRIPPER = 1
    CLUTCH = 2
    ORIENTATION = 4
    PRESENCE = 8


_ALL_BUTTONS = int(Buttons.GRIPPER | Buttons.CLUTCH | Buttons.ORIENTATION | Buttons.PRESENCE)
# the bits as plain ints for the flag properties: IntFlag's `&` builds a Buttons through the
# enum machinery, about 2 us a call, and C-IAC reads the orientation pedal every tick
_GRIPPER, _CLUTCH = int(Buttons.GRIPPER), int(Buttons.CLUTCH)
_ORIENTATION, _PRESENCE = int(Buttons.ORIENTATION), int(Buttons.PRESENCE)


class _ArrayEquality:
    """Field-wise equality for the frozen dataclasses below (numpy arrays have no truth value)."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False, init=False)
class Sigma7State(_ArrayEquality):
    """One master sample in the device's base frame (SI units); `timestamp` is the device clock."""

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    gripper_angle: float
    gripper_velocity: float
    buttons: Buttons
    sequence: int = 0
    timestamp: float = 0.0

    def __init__(self, position: object, rotation: object, linear_velocity: object,
                 angular_velocity: object, gripper_angle: float, gripper_velocity: float,
                 buttons: int, sequence: int = 0, timestamp: float = 0.0) -> None:
        """Private read-only float64 copies of the arrays (shape-checked, ValueError otherwise),
        floats, and the mask as Buttons (ValueError for bits beyond the four); in C, as this
        runs 1000 times a second per master on the emulated device's side."""
        _wire.init_state(self, position, rotation, linear_velocity, angular_velocity,
                         gripper_angle, gripper_velocity, buttons, sequence, timestamp)

    @property
    def gripper_button(self) -> bool:
        return int(self.buttons) & _GRIPPER != 0

    @property
    def clutch(self) -> bool:
        return int(self.buttons) & _CLUTCH != 0

    @property
    def orientation_pedal(self) -> bool:
        return int(self.buttons) & _ORIENTATION != 0

    @property
    def present(self) -> bool:
        return int(self.buttons) & _PRESENCE != 0


@dataclass(frozen=True, eq=False, init=False)
class ForceCommand(_ArrayEquality):
    """Force (N) and torque (N m) on the master's end effector, and the gripper force (N)."""

    force: np.ndarray
    torque: np.ndarray
    gripper_force: float
    sequence: int = 0
    timestamp: float = 0.0

    def __init__(self, force: object, torque: object, gripper_force: float, sequence: int = 0,
                 timestamp: float = 0.0) -> None:
        """Private read-only float64 copies of force and torque (shape-checked) and floats (C)."""
        _wire.init_force(self, force, torque, gripper_force, sequence, timestamp)


_BUTTON_VALUES = tuple(Buttons(mask) for mask in range(_ALL_BUTTONS + 1))
_wire.bind(Sigma7State, ForceCommand, _BUTTON_VALUES, ORTHONORMAL_TOL)

REJECT_REASONS = ("bad_magic", "bad_version", "bad_type", "bad_length", "bad_crc", "bad_tag",
                  "non_finite", *STATE_REASONS, *FORCE_REASONS, "bad_buttons", "bad_rotation", "duplicate_sequence",
                  "old_sequence", "stale_timestamp",
                  "bad_hello")  # the last one is counted by an authenticated Sigma7Client

# The codec itself (docstrings in the C source):
#   encode_frame(frame_type, sequence, timestamp, payload, key=None): low level on purpose,
#     so tests and fault injection can build frames the typed encoders refuse;
#   state_payload(state), encode_state(state, key=None), encode_force(cmd, key=None): raise
#     ValueError for a non-finite or out-of-range value (nothing beyond the sigma.7 is sent);
#   rotation_error(r): (||R^T R - I||_F, det R) of 9 row-major numbers;
#   StreamDecoder(frame_type=FrameType.STATE, key=None): bytes in, checked messages out.
crc32 = _wire.crc32
encode_frame = _wire.encode_frame
state_payload = _wire.state_payload
encode_state = _wire.encode_state
encode_force = _wire.encode_force
rotation_error = _wire.rotation_error
StreamDecoder = _wire.StreamDecoder
