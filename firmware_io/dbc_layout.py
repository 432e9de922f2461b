"""One DBC message's packing, compiled from the definition cantools parsed.

cantools reads psm.dbc and knows every signal's start bit, length, byte order, sign and
float type; its own codec walks those signals through bitstruct, about 20-30 us a frame.
The joint bus carries four frames every millisecond per arm, so this module turns the
message into a table (byte offset and struct code per signal, in start-bit order) and
hands it to the compiled `firmware_io._psm_wire.Layout`, which packs a frame straight
into a `can.Message` and decodes one into its frame tuple in about a microsecond. The
DBC stays the only statement of the layout. The table form covers byte-aligned
little-endian integers and IEEE floats with scale 1 and offset 0 (all of psm.dbc); a
message it cannot express (bit fields, big-endian signals, scaling) is refused with the
reason. `tests/test_dbc_layout.py` checks the bytes and values against cantools.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import can
import cantools

from firmware_io._psm_wire import Layout

_INT_CODES = {8: "b", 16: "h", 32: "i", 64: "q"}
_FLOAT_CODES = {32: "f", 64: "d"}


def layout_table(message: cantools.database.can.Message) -> tuple[tuple[int, str], ...]:
    """(byte offset, struct code) of each signal of `message` in start-bit order; ValueError
    naming the first signal the table cannot express."""
    table, cursor = [], 0
    for signal in sorted(message.signals, key=lambda s: s.start):
        code = (_FLOAT_CODES if signal.is_float else _INT_CODES).get(signal.length)
        why = (
            "is not little-endian" if signal.byte_order != "little_endian"
            else "does not start on a byte" if signal.start % 8
            else "overlaps the signal before it" if signal.start < cursor
            else "is scaled or offset" if signal.scale != 1 or signal.offset != 0
            else "is multiplexed" if signal.is_multiplexer or signal.multiplexer_ids
            else f"is {signal.length} bits long" if code is None
            else "does not fit the frame" if signal.start + signal.length > message.length * 8
            else None
        )
        if why is not None:
            raise ValueError(f"{message.name}.{signal.name} {why}: not a byte-aligned layout")
        table.append((signal.start // 8, code if signal.is_float or signal.is_signed else code.upper()))
        cursor = signal.start + signal.length
    return tuple(table)


def signal_names(message: cantools.database.can.Message) -> tuple[str, ...]:
    """The signals of `message` in the order its layout packs them (start bit)."""
    return tuple(s.name for s in sorted(message.signals, key=lambda s: s.start))


def compile_layout(
    message: cantools.database.can.Message,
    *,
    shape: Sequence[int] | None = None,
    enums: Mapping[str, Mapping[int, str]] | None = None,
    finite: bool = False,
    frame: type[tuple] | None = None,
) -> Layout:
    """`message`'s compiled packing, building `can.Message`s with its id and CAN FD flags.

    `shape` groups the decoded values (0: one value, n: a tuple of the next n), `enums`
    names raw values of the signals it lists (an unnamed one decodes as "bad_enum"),
    `finite` rejects non-finite floats ("non_finite"), `frame` is the tuple class built.
    """
    enums = enums or {}
    return Layout(
        message.name, message.length, layout_table(message),
        shape=shape, enums=[enums.get(name) for name in signal_names(message)] if enums else None,
        finite=finite, frame=frame, message_type=can.Message, frame_id=message.frame_id,
        is_extended_id=message.is_extended_frame, is_fd=message.is_fd, bitrate_switch=message.is_fd,
    )
