"""sigma.7 frames: round trips, framing across reads, resynchronisation, every reject reason."""
from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sigma7_samples import assert_sane_state, forces, random_force, random_state, states

from firmware_io.sigma7 import (
    MAX_FRAME,
    REJECT_REASONS,
    Buttons,
    ForceCommand,
    FrameType,
    Sigma7State,
    StreamDecoder,
    encode_force,
    encode_frame,
    encode_state,
)
from firmware_io.sigma7_frames import STATE_PAYLOAD


def _stream(n: int, seed: int = 0) -> tuple[list[Sigma7State], list[bytes]]:
    rng = np.random.default_rng(seed)
    sent = [random_state(rng, sequence=i + 1, timestamp=i * 1e-3) for i in range(n)]
    return sent, [encode_state(s) for s in sent]


def _state_payload(state: Sigma7State, **override: object) -> bytes:
    """The STATE payload of `state`, with fields overridden by raw values (may be invalid)."""
    fields = {"position": state.position.tolist(), "rotation": state.rotation.ravel().tolist(),
              "linear_velocity": state.linear_velocity.tolist(),
              "angular_velocity": state.angular_velocity.tolist(),
              "gripper": [state.gripper_angle, state.gripper_velocity], "buttons": int(state.buttons)}
    fields.update(override)
    values = [*fields["position"], *fields["rotation"], *fields["linear_velocity"],
              *fields["angular_velocity"], *fields["gripper"]]
    return STATE_PAYLOAD.pack(*values, fields["buttons"])


def test_frame_sizes_match_the_documented_layout():
    state = random_state(np.random.default_rng(1), 5, 0.25)
    frame = encode_state(state)
    assert len(frame) == 186 and len(encode_force(random_force(np.random.default_rng(1)))) == 78
    assert frame[:4] == b"S7\x01\x01" and struct.unpack_from("<HId", frame, 4) == (164, 5, 0.25)
    assert struct.unpack_from("<3d", frame, 18) == tuple(state.position)
    assert struct.unpack_from("<I", frame, 178)[0] == int(state.buttons)
    assert struct.unpack_from("<I", frame, 182)[0] == zlib.crc32(frame[:182])


@settings(max_examples=200, deadline=None)
@given(states)
def test_state_round_trip(state):
    decoded = StreamDecoder().feed(encode_state(state))
    assert decoded == [state]


@settings(max_examples=200, deadline=None)
@given(forces)
def test_force_round_trip(cmd):
    assert StreamDecoder(FrameType.FORCE).feed(encode_force(cmd)) == [cmd]


def test_byte_by_byte_and_concatenated_give_the_same_states():
    sent, frames = _stream(50)
    one_by_one = StreamDecoder()
    got = [s for byte in b"".join(frames) for s in one_by_one.feed(bytes([byte]))]
    assert got == sent and StreamDecoder().feed(b"".join(frames)) == sent
    assert one_by_one.accepted == 50 and not one_by_one.rejected


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 600), min_size=1, max_size=40))
def test_any_split_of_the_stream_gives_every_state(cuts):
    sent, frames = _stream(20, seed=3)
    data, decoder, got, pos = b"".join(frames), StreamDecoder(), [], 0
    for cut in cuts + [len(b"".join(frames))]:
        got += decoder.feed(data[pos:pos + cut])
        pos += cut
    assert got == sent


@settings(max_examples=100, deadline=None)
@given(st.lists(st.binary(max_size=300), min_size=21, max_size=21))
def test_garbage_between_frames_loses_no_valid_frame(garbage):
    sent, frames = _stream(20, seed=4)
    data = b"".join(g + f for g, f in zip(garbage, frames + [b""]))
    decoder = StreamDecoder()
    assert decoder.feed(data) == sent
    assert decoder.buffered < MAX_FRAME


def test_garbage_runs_are_counted_once_and_skipped():
    sent, frames = _stream(3)
    decoder = StreamDecoder()
    assert decoder.feed(b"\x00" * 10 + frames[0] + b"xyz" + frames[1] + frames[2]) == sent
    assert decoder.rejected == {"bad_magic": 2} and decoder.skipped_bytes == 13


def test_buffer_stays_bounded_under_garbage():
    decoder, rng = StreamDecoder(), np.random.default_rng(5)
    for _ in range(100):
        decoder.feed(rng.integers(0, 256, 10_000, dtype=np.uint8).tobytes())
        assert decoder.buffered < MAX_FRAME
    assert decoder.feed(b"S" * 100_000) == [] and decoder.buffered == 1


def _bad_frames() -> dict[str, bytes]:
    """One frame per reject reason, each following a valid frame with sequence 10, t = 1.0."""
    state = random_state(np.random.default_rng(6), sequence=11, timestamp=2.0)
    good = encode_state(state)
    rotation = np.eye(3).ravel().tolist()
    return {
        "bad_version": good[:2] + b"\x02" + good[3:],
        "bad_type": encode_force(ForceCommand(np.ones(3), np.full(3, 0.1), 0.0, 11, 2.0)),
        "bad_length": encode_frame(FrameType.STATE, 11, 2.0, _state_payload(state) + b"\0"),
        "bad_crc": good[:-1] + bytes([good[-1] ^ 1]),
        "non_finite": encode_frame(FrameType.STATE, 11, 2.0, _state_payload(state, position=[0, math.nan, 0])),
        "bad_buttons": encode_frame(FrameType.STATE, 11, 2.0, _state_payload(state, buttons=16)),
        "bad_rotation": encode_frame(FrameType.STATE, 11, 2.0,
                                     _state_payload(state, rotation=[1, 0, 0, 0, 1, 0, 0, 0, 1.001])),
        "duplicate_sequence": encode_state(random_state(np.random.default_rng(7), 10, 1.5)),
        "old_sequence": encode_state(random_state(np.random.default_rng(7), 9, 1.5)),
        "stale_timestamp": encode_state(random_state(np.random.default_rng(7), 11, 0.5)),
        "mirrored_rotation": encode_frame(FrameType.STATE, 11, 2.0,
                                          _state_payload(state, rotation=[-x for x in rotation])),
        "non_finite_timestamp": encode_frame(FrameType.STATE, 11, math.inf, _state_payload(state)),
    }


@pytest.mark.parametrize("case", sorted(_bad_frames()))
def test_each_bad_frame_is_refused_for_its_reason(case):
    reason = {"mirrored_rotation": "bad_rotation", "non_finite_timestamp": "non_finite"}.get(case, case)
    first = encode_state(random_state(np.random.default_rng(8), sequence=10, timestamp=1.0))
    after = encode_state(random_state(np.random.default_rng(9), sequence=12, timestamp=3.0))
    decoder = StreamDecoder()
    got = decoder.feed(first + _bad_frames()[case] + after)
    assert [s.sequence for s in got] == [10, 12]
    assert decoder.rejected[reason] == 1 and sum(decoder.rejected.values()) == 1
    assert decoder.accepted == 2 and decoder.missed == 1
    assert reason in REJECT_REASONS


def test_rotation_tolerance_is_the_documented_one():
    state = random_state(np.random.default_rng(10), sequence=1)
    for scale, accepted in ((1 + 4e-7, 1), (1 + 6e-7, 0)):  # ||R^T R - I|| = 2 (scale - 1)
        r = (np.eye(3) * [scale, 1, 1]).ravel().tolist()
        frame = encode_frame(FrameType.STATE, 1, 0.0, _state_payload(state, rotation=r))
        assert StreamDecoder().feed(frame).__len__() == accepted


def test_encoders_refuse_non_finite_and_misshapen_values():
    state = random_state(np.random.default_rng(11))
    with pytest.raises(ValueError, match="non-finite"):
        encode_state(Sigma7State(state.position, state.rotation, [0, math.inf, 0],
                                 state.angular_velocity, 0.1, 0.0, Buttons(0)))
    with pytest.raises(ValueError, match="non-finite"):
        encode_force(ForceCommand([0, 0, 0], [0, 0, 0], math.nan))
    with pytest.raises(ValueError, match="shape"):
        ForceCommand([0, 0], [0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="bits"):
        Sigma7State(state.position, state.rotation, state.linear_velocity,
                    state.angular_velocity, 0.1, 0.0, 32)
    with pytest.raises(ValueError, match="u32"):
        encode_state(Sigma7State(state.position, state.rotation, state.linear_velocity,
                                 state.angular_velocity, 0.1, 0.0, Buttons(0), sequence=2**32))


def test_decoded_arrays_are_read_only_and_buttons_read_as_flags():
    state = random_state(np.random.default_rng(12))
    state = Sigma7State(state.position, state.rotation, state.linear_velocity, state.angular_velocity,
                        0.2, 0.0, Buttons.CLUTCH | Buttons.PRESENCE, 1)
    got = StreamDecoder().feed(encode_state(state))[0]
    assert (got.clutch, got.present, got.orientation_pedal, got.gripper_button) == (True, True, False, False)
    with pytest.raises(ValueError):
        got.position[0] = 1.0


def test_decoder_only_decodes_state_or_force():
    with pytest.raises(ValueError, match="STATE or FORCE"):
        StreamDecoder(FrameType.HELLO)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=2000), st.binary(max_size=400))
def test_arbitrary_bytes_never_raise_or_yield_bad_values(junk, more):
    sent, frames = _stream(2, seed=13)
    decoder = StreamDecoder()
    out = decoder.feed(junk) + decoder.feed(frames[0] + more) + decoder.feed(frames[1])
    for state in out:
        assert_sane_state(state)
    assert decoder.buffered < MAX_FRAME


# --- the sigma.7's physical range (firmware_io/sigma7_limits.py) ----------------------
#: FORCE payloads (fx fy fz tx ty tz fg): the reason each is refused for, None if it passes
FORCE_CASES = [
    ("force_1e300", [1e300, 0, 0, 0, 0, 0, 0], "force_out_of_range"),
    ("force_21N", [0, 0, 21.0, 0, 0, 0, 0], "force_out_of_range"),
    ("force_21N_as_a_norm", [12.2, 12.2, 12.2, 0, 0, 0, 0], "force_out_of_range"),  # 21.13 N, 12.2 N each
    ("force_nan", [math.nan, 0, 0, 0, 0, 0, 0], "non_finite"),
    ("force_at_20N", [0, -20.0, 0, 0, 0, 0, 0], None),
    ("torque_0.41", [0, 0, 0, 0.41, 0, 0, 0], "torque_out_of_range"),
    ("torque_at_0.4", [0, 0, 0, 0, 0, -0.4, 0], None),
    ("gripper_8.01", [0, 0, 0, 0, 0, 0, 8.01], "gripper_force_out_of_range"),
    ("gripper_minus_1e300", [0, 0, 0, 0, 0, 0, -1e300], "gripper_force_out_of_range"),
    ("gripper_at_minus_8", [0, 0, 0, 0, 0, 0, -8.0], None),
    ("all_at_their_limits", [20.0, 0, 0, 0, 0.4, 0, 8.0], None),
]


@pytest.mark.parametrize("values, reason", [c[1:] for c in FORCE_CASES], ids=[c[0] for c in FORCE_CASES])
def test_force_frames_beyond_the_sigma7_are_refused_and_counted_by_reason(values, reason):
    decoder = StreamDecoder(FrameType.FORCE)
    got = decoder.feed(encode_frame(FrameType.FORCE, 1, 0.0, struct.pack("<7d", *values)))
    if reason is None:
        assert len(got) == 1 and decoder.accepted == 1 and not decoder.rejected
        assert [*got[0].force, *got[0].torque, got[0].gripper_force] == values
    else:
        assert got == [] and decoder.rejected == {reason: 1} and decoder.accepted == 0
        assert reason in REJECT_REASONS


@pytest.mark.parametrize("values, reason", [c[1:] for c in FORCE_CASES], ids=[c[0] for c in FORCE_CASES])
def test_the_force_encoder_puts_nothing_beyond_the_sigma7_on_the_wire(values, reason):
    cmd = ForceCommand(values[0:3], values[3:6], values[6])
    if reason is None:
        assert len(encode_force(cmd)) == 78
    else:
        with pytest.raises(ValueError, match="non-finite" if reason == "non_finite" else "exceeds the sigma.7"):
            encode_force(cmd)


#: STATE fields overridden in a valid state: the reason each is refused for, None if it passes
STATE_CASES = [
    ("position_at_1m", {"position": [1.0, -1.0, 0.5]}, None),
    ("position_1.001m", {"position": [0.0, 1.001, 0.0]}, "position_out_of_range"),
    ("position_1e300", {"position": [0.0, 0.0, -1e300]}, "position_out_of_range"),
    ("velocity_at_10", {"linear_velocity": [6.0, 8.0, 0.0]}, None),
    ("velocity_10.1", {"linear_velocity": [0.0, 0.0, 10.1]}, "velocity_out_of_range"),
    ("angular_velocity_at_50", {"angular_velocity": [30.0, 0.0, -40.0]}, None),
    ("angular_velocity_51", {"angular_velocity": [51.0, 0.0, 0.0]}, "velocity_out_of_range"),
    ("gripper_velocity_at_50", {"gripper": [0.2, -50.0]}, None),
    ("gripper_velocity_1e300", {"gripper": [0.2, 1e300]}, "velocity_out_of_range"),
    ("gripper_angle_at_pi", {"gripper": [math.pi, 0.0]}, None),
    ("gripper_angle_3.2", {"gripper": [-3.2, 0.0]}, "gripper_angle_out_of_range"),
]


@pytest.mark.parametrize("override, reason", [c[1:] for c in STATE_CASES], ids=[c[0] for c in STATE_CASES])
def test_states_beyond_the_sigma7_are_refused_and_counted_by_reason(override, reason):
    state = random_state(np.random.default_rng(14), sequence=1)
    decoder = StreamDecoder()
    got = decoder.feed(encode_frame(FrameType.STATE, 1, 0.0, _state_payload(state, **override)))
    if reason is None:
        assert len(got) == 1 and decoder.accepted == 1 and not decoder.rejected
        assert_sane_state(got[0])
    else:
        assert got == [] and decoder.rejected == {reason: 1}
        assert reason in REJECT_REASONS
    fields = {"position": state.position, "linear_velocity": state.linear_velocity,
              "angular_velocity": state.angular_velocity, "gripper_angle": state.gripper_angle,
              "gripper_velocity": state.gripper_velocity, **override}
    if "gripper" in fields:
        fields["gripper_angle"], fields["gripper_velocity"] = fields.pop("gripper")
    typed = Sigma7State(rotation=state.rotation, buttons=state.buttons, sequence=1, **fields)
    if reason is None:
        assert StreamDecoder().feed(encode_state(typed)) == [typed]
    else:
        with pytest.raises(ValueError, match="it is never put on the wire"):
            encode_state(typed)
