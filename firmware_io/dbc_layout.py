"""Packing of one DBC message, compiled from the definition cantools parsed.

cantools reads psm.dbc and knows every signal's start bit, length, byte order, sign and
float type; it packs a frame by walking those signals through bitstruct, about 20-30 us
a frame here. The joint bus carries four frames every millisecond, so where a message's
signals are all byte-aligned little-endian integers or IEEE floats with scale 1 and
offset 0 (all of psm.dbc), the same layout is one `struct.Struct` built from cantools'
signal definitions, about 1 us a frame. A message the struct form cannot express
(bit fields, big-endian signals, scaling) keeps cantools' own codec, so any DBC works.
`tests/test_dbc_layout.py` checks that both give the same bytes and values.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Protocol

import cantools

_FLOAT32 = struct.Struct("<f")
_INT_FORMATS = {8: "b", 16: "h", 32: "i", 64: "q"}
_FLOAT_FORMATS = {32: "f", 64: "d"}


class MessageLayout(Protocol):
    """Signal values in start-bit order <-> the frame's payload bytes (raw values, no scaling)."""

    signal_names: tuple[str, ...]
    length: int

    def pack(self, values: Sequence[float | int]) -> bytes: ...

    def unpack(self, data: bytes | bytearray) -> tuple[float | int, ...]: ...


def _struct_format(message: cantools.database.can.Message) -> str | None:
    """The struct format of `message` in start-bit order, or None if it has a bit field."""
    parts, cursor = ["<"], 0
    for signal in sorted(message.signals, key=lambda s: s.start):
        if signal.byte_order != "little_endian" or signal.start % 8 or signal.start < cursor:
            return None
        if signal.scale != 1 or signal.offset != 0 or signal.is_multiplexer or signal.multiplexer_ids:
            return None
        table = _FLOAT_FORMATS if signal.is_float else _INT_FORMATS
        code = table.get(signal.length)
        if code is None:
            return None
        parts.append("x" * ((signal.start - cursor) // 8))
        parts.append(code if signal.is_float or signal.is_signed else code.upper())
        cursor = signal.start + signal.length
    if cursor > message.length * 8:
        return None
    parts.append("x" * (message.length - cursor // 8))
    return "".join(parts)


def _float32_or_inf(value: float | int) -> float | int:
    if isinstance(value, float):
        try:
            _FLOAT32.pack(value)
        except OverflowError:
            return math.copysign(math.inf, value)
    return value


class StructLayout:
    """A byte-aligned message: one precompiled `struct.Struct`."""

    def __init__(self, message: cantools.database.can.Message, fmt: str) -> None:
        ordered = sorted(message.signals, key=lambda s: s.start)
        self.signal_names = tuple(s.name for s in ordered)
        self.length = message.length
        self._struct = struct.Struct(fmt)
        self.pack = self._pack
        self.unpack = self._struct.unpack

    def _pack(self, values: Sequence[float | int]) -> bytes:
        try:
            return self._struct.pack(*values)
        except OverflowError:  # a float beyond float32: cantools writes it as +-inf, so do we
            return self._struct.pack(*(_float32_or_inf(v) for v in values))


class CantoolsLayout:
    """Any other message: cantools' own codec, behind the same interface."""

    def __init__(self, message: cantools.database.can.Message) -> None:
        self._message = message
        self.signal_names = tuple(s.name for s in sorted(message.signals, key=lambda s: s.start))
        self.length = message.length

    def pack(self, values: Sequence[float | int]) -> bytes:
        data = dict(zip(self.signal_names, values, strict=True))
        return self._message.encode(data, scaling=False, strict=False)

    def unpack(self, data: bytes | bytearray) -> tuple[float | int, ...]:
        decoded = self._message.decode(bytes(data), decode_choices=False, scaling=False)
        return tuple(decoded[name] for name in self.signal_names)


def compile_layout(message: cantools.database.can.Message) -> MessageLayout:
    """The fastest exact packing of `message`: a struct where the layout allows, else cantools."""
    fmt = _struct_format(message)
    return CantoolsLayout(message) if fmt is None else StructLayout(message, fmt)
