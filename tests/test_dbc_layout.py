"""The compiled DBC layouts give exactly cantools' bytes and values (firmware_io side)."""
from __future__ import annotations

import math
import struct

import cantools
import numpy as np
import pytest

from firmware_io.dbc_layout import CantoolsLayout, StructLayout, compile_layout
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


def test_every_psm_message_compiles_to_a_struct():
    for message in load_database().messages:
        assert isinstance(compile_layout(message), StructLayout), message.name


@pytest.mark.parametrize("name", [m.name for m in load_database().messages])
def test_struct_layout_matches_cantools_bytes_and_values(name):
    message = load_database().get_message_by_name(name)
    layout = compile_layout(message)
    reference = CantoolsLayout(message)
    assert layout.signal_names == reference.signal_names
    rng = np.random.default_rng(7)
    signals = {s.name: s for s in message.signals}
    for _ in range(300):
        values = [_random_raw(signals[n], rng) for n in layout.signal_names]
        data = layout.pack(values)
        assert data == reference.pack(values)
        assert len(data) == message.length
        ours, theirs = layout.unpack(data), reference.unpack(data)
        assert all(_same(a, b) for a, b in zip(ours, theirs, strict=True))
        random_bytes = rng.integers(0, 256, message.length, dtype=np.uint8).tobytes()
        ours, theirs = layout.unpack(random_bytes), reference.unpack(random_bytes)
        assert all(_same(a, b) for a, b in zip(ours, theirs, strict=True))


def test_a_bit_field_message_keeps_cantools_codec():
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A B\n'
        'BO_ 100 PACKED: 2 A\n SG_ low : 0|4@1+ (1,0) [0|15] "" B\n SG_ high : 4|12@1+ (1,0) [0|4095] "" B\n',
        database_format="dbc",
    )
    layout = compile_layout(db.get_message_by_name("PACKED"))
    assert isinstance(layout, CantoolsLayout)
    assert layout.unpack(layout.pack((9, 1234))) == (9, 1234)


def test_a_scaled_signal_keeps_cantools_codec():
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A B\nBO_ 101 SCALED: 2 A\n SG_ angle : 0|16@1- (0.01,0) [-300|300] "deg" B\n',
        database_format="dbc",
    )
    assert isinstance(compile_layout(db.get_message_by_name("SCALED")), CantoolsLayout)


def test_a_too_short_payload_is_an_error_not_a_value():
    layout = compile_layout(load_database().get_message_by_name("PSM1_STATE"))
    with pytest.raises(struct.error):
        layout.unpack(b"\x00" * 10)
