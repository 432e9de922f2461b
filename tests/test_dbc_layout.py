"""The compiled DBC layouts give exactly cantools' bytes and values (firmware_io side)."""
from __future__ import annotations

import math

import can
import cantools
import numpy as np
import pytest

from firmware_io._psm_wire import Layout, message_copy
from firmware_io.dbc_layout import compile_layout, layout_table, signal_names
from firmware_io.psm_codec import load_database


def _random_raw(signal, rng: np.random.Generator) -> float | int:
    if signal.is_float:
        pick = rng.integers(0, 10)
        special = {0: math.nan, 1: math.inf, 2: -math.inf, 3: 1e300, 4: -1e300, 5: 3.4028235e38}
        return special.get(int(pick), float(rng.normal(0.0, 10.0 ** rng.integers(-6, 6))))
    low = -(2 ** (signal.length - 1)) if signal.is_signed else 0
    high = 2 ** (signal.length - 1) if signal.is_signed else 2**signal.length
    return int(rng.integers(low, high))


def _same(a: float | int, b: float | int) -> bool:
    return (isinstance(a, float) and math.isnan(a) and math.isnan(b)) or a == b


def _cantools_pack(message, values) -> bytes:
    return message.encode(dict(zip(signal_names(message), values, strict=True)), scaling=False, strict=False)


def _cantools_unpack(message, data: bytes) -> tuple:
    decoded = message.decode(bytes(data), decode_choices=False, scaling=False)
    return tuple(decoded[name] for name in signal_names(message))


@pytest.mark.parametrize("name", [m.name for m in load_database().messages])
def test_layout_matches_cantools_bytes_and_values(name):
    """Random raw values (NaN, +-inf, beyond float32, every integer range) and random bytes."""
    message = load_database().get_message_by_name(name)
    layout = compile_layout(message)
    rng = np.random.default_rng(7)
    signals = {s.name: s for s in message.signals}
    for _ in range(300):
        values = [_random_raw(signals[n], rng) for n in signal_names(message)]
        data = layout.pack(*values)
        assert bytes(data) == _cantools_pack(message, values)
        assert len(data) == message.length == layout.length
        ours, theirs = layout.decode(data), _cantools_unpack(message, data)
        assert all(_same(a, b) for a, b in zip(ours, theirs, strict=True))
        random_bytes = rng.integers(0, 256, message.length, dtype=np.uint8).tobytes()
        ours, theirs = layout.decode(random_bytes), _cantools_unpack(message, random_bytes)
        assert all(_same(a, b) for a, b in zip(ours, theirs, strict=True))


def test_message_carries_the_dbc_id_and_fd_flags():
    message = load_database().get_message_by_name("PSM2_HEARTBEAT")
    msg = compile_layout(message).message(7, 2)
    reference = can.Message(arbitration_id=0x230, data=bytes([7, 2]) + bytes(6), is_fd=True, bitrate_switch=True,
                            is_extended_id=False)
    assert isinstance(msg, can.Message) and msg.equals(reference)
    assert (msg.dlc, msg.channel, msg.is_rx, msg.timestamp, type(msg.data)) == (8, None, True, 0.0, bytearray)


def test_message_copy_is_a_full_copy_with_its_own_data():
    original = can.Message(timestamp=1.5, arbitration_id=0x120, data=b"\x01\x02", is_fd=True, bitrate_switch=True,
                           error_state_indicator=True, is_extended_id=False, channel="a", is_rx=False)
    copy = message_copy(original, "b", True)
    assert copy.equals(original, check_channel=False, check_direction=False)
    assert (copy.channel, copy.is_rx, copy.timestamp, copy.dlc) == ("b", True, 1.5, 2)
    copy.data[0] = 9
    assert original.data[0] == 1


def test_shapes_enums_and_finiteness_decide_the_decoded_frame():
    layout = Layout("T", 12, ((0, "H"), (2, "B"), (4, "f"), (8, "f")), shape=(0, 0, 2),
                    enums=(None, {1: "ONE"}, None, None), finite=True)
    assert layout.decode(layout.pack(5, "ONE", (0.5, -2.0))) == (5, "ONE", (0.5, -2.0))
    assert layout.decode(bytes([5, 0, 2]) + bytes(9)) == "bad_enum"  # raw 2 has no name
    assert layout.decode(layout.pack(5, "ONE", (0.5, math.nan))) == "non_finite"
    assert layout.decode(bytes(11)) == "bad_length"
    with pytest.raises(ValueError, match="needs 2 values"):
        layout.pack(5, "ONE", (0.5,))
    with pytest.raises(KeyError):
        layout.pack(5, "TWO", (0.5, 0.5))
    with pytest.raises(OverflowError):
        layout.pack(65536, "ONE", (0.5, 0.5))
    with pytest.raises(TypeError):
        layout.pack(5.0, "ONE", (0.5, 0.5))


@pytest.mark.parametrize("signal, why", [
    ('SG_ low : 0|4@1+ (1,0) [0|15] "" B\n SG_ high : 4|12@1+ (1,0) [0|4095] "" B', "is 4 bits long"),
    ('SG_ late : 4|8@1+ (1,0) [0|255] "" B', "does not start on a byte"),
    ('SG_ angle : 0|16@1- (0.01,0) [-300|300] "deg" B', "is scaled or offset"),
    ('SG_ angle : 7|16@0- (1,0) [0|0] "" B', "is not little-endian"),
])
def test_a_layout_the_table_cannot_express_is_refused_with_the_reason(signal, why):
    db = cantools.database.load_string(f'VERSION ""\nBU_: A B\nBO_ 100 ODD: 2 A\n {signal}\n', database_format="dbc")
    with pytest.raises(ValueError, match=why):
        layout_table(db.get_message_by_name("ODD"))


def test_a_table_outside_the_frame_is_refused_by_the_compiled_layout():
    with pytest.raises(ValueError, match="does not fit"):
        Layout("T", 4, ((2, "f"),))
    with pytest.raises(ValueError, match="overlaps"):
        Layout("T", 8, ((0, "f"), (2, "f")))
