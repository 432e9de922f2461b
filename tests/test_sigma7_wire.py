"""The C codec (firmware_io._sigma7_wire) against independent references: zlib's CRC-32, the
documented layout and reasons, numpy's rotation figures, the range checks' sentences, and the
message constructors' copies and refusals."""
from __future__ import annotations

import gc
import struct
import sys
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from sigma7_samples import random_force, random_state

from firmware_io import _sigma7_wire, sigma7_limits
from firmware_io.sigma7 import (
    REJECT_REASONS,
    Buttons,
    ForceCommand,
    FrameType,
    Sigma7State,
    StreamDecoder,
    encode_force,
    encode_frame,
    encode_state,
    state_payload,
)
from firmware_io.sigma7_frames import CRC, FORCE_PAYLOAD, HEADER, STATE_PAYLOAD, TAG_SIZE, crc32, rotation_error


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_crc32_is_zlibs(data):
    assert crc32(data) == zlib.crc32(data)


def test_the_c_layout_and_reasons_are_the_documented_ones():
    assert (_sigma7_wire.HEADER_SIZE, _sigma7_wire.CRC_SIZE, _sigma7_wire.TAG_SIZE) == (HEADER.size, CRC.size, TAG_SIZE)
    assert _sigma7_wire.STATE_PAYLOAD_SIZE == STATE_PAYLOAD.size
    assert _sigma7_wire.FORCE_PAYLOAD_SIZE == FORCE_PAYLOAD.size
    assert set(_sigma7_wire.REASONS) == set(REJECT_REASONS) - {"bad_hello"}


def test_a_keyed_frame_is_hmac_over_header_and_payload_then_crc():
    import hmac

    key, payload = b"k" * 32, bytes(range(56))
    frame = encode_frame(FrameType.FORCE, 7, 0.5, payload, key)
    body = HEADER.pack(b"S7", 1, FrameType.AUTH_FORCE, 56, 7, 0.5) + payload
    assert frame == body + hmac.digest(key, body, "sha256") + CRC.pack(zlib.crc32(body + frame[74:106]))


def test_rotation_error_is_the_frobenius_norm_and_determinant():
    rng = np.random.default_rng(3)
    for r in [*Rotation.random(50, random_state=4).as_matrix(), *rng.normal(size=(50, 3, 3))]:
        err, det = rotation_error(r.ravel().tolist())
        assert err == pytest.approx(np.linalg.norm(r.T @ r - np.eye(3)), rel=1e-12, abs=1e-15)
        assert det == pytest.approx(np.linalg.det(r), rel=1e-9, abs=1e-15)
        assert rotation_error(r) == rotation_error(r.T.copy().T) == (err, det)  # arrays of any strides
    with pytest.raises(ValueError, match="9 numbers"):
        rotation_error([1.0] * 8)
    with pytest.raises(ValueError, match="9 numbers"):
        rotation_error(np.zeros(12))


#: a value beyond each bound, and the sentence the range checks give for it
SENTENCES = [
    ("force", [0, 0, 21.0, 0, 0, 0, 0], "|force| = 21 N exceeds the sigma.7's 20.0 N"),
    ("force", [1e300, 0, 0, 0, 0, 0, 0], "|force| = 1e+300 N exceeds the sigma.7's 20.0 N"),
    ("force", [0, 0, 0, 0.3, 0.4, 0, 0], "|torque| = 0.5 N m exceeds the sigma.7's 0.4 N m"),
    ("force", [0, 0, 0, 0, 0, 0, -8.25], "gripper force -8.25 N exceeds the sigma.7's +-8.0 N"),
    ("state", {0: 0.25, 1: 1.001}, "position [0.25, 1.001, 0.0] m leaves +-1.0 m"),
    ("state", {12: 1e200, 13: 1e200}, "|linear velocity| = 1.41421e+200 m/s exceeds 10.0 m/s"),
    ("state", {15: 30.0, 17: 40.5}, "|angular velocity| = 50.4009 rad/s exceeds 50.0 rad/s"),
    ("state", {19: -51.0}, "gripper velocity -51 rad/s exceeds +-50.0 rad/s"),
    ("state", {18: 3.25}, "gripper angle 3.25 rad leaves +-pi rad"),
]


@pytest.mark.parametrize("kind, values, sentence", SENTENCES)
def test_range_checks_say_what_is_beyond_which_bound(kind, values, sentence):
    if kind == "force":
        assert sigma7_limits.force_violation(values)[1] == sentence
        with pytest.raises(ValueError) as refused:
            encode_force(ForceCommand(values[0:3], values[3:6], values[6]))
        assert str(refused.value) == f"force command: {sentence}; it is never put on the wire"
    else:
        state = [0.0] * 20
        state[3] = state[7] = state[11] = 1.0
        for i, v in values.items():
            state[i] = v
        assert sigma7_limits.state_violation(state)[1] == sentence
        typed = Sigma7State(state[0:3], np.reshape(state[3:12], (3, 3)), state[12:15], state[15:18],
                            state[18], state[19], Buttons(0))
        with pytest.raises(ValueError) as refused:
            encode_state(typed)
        assert str(refused.value) == f"sigma.7 state: {sentence}; it is never put on the wire"


def test_beyond_stops_reads_arrays_and_sequences_alike():
    for position, beyond in (([0.0, 1.0, -1.0], False), ([0.0, -1.0000001, 0.0], True), ([2, 0, 0], True)):
        assert sigma7_limits.beyond_stops(position) is beyond
        assert sigma7_limits.beyond_stops(np.array(position, dtype=float)) is beyond
        assert sigma7_limits.beyond_stops(np.array(position, dtype=float)[::-1]) is beyond  # strided


def test_a_constructed_state_holds_private_read_only_float64_copies():
    position, rotation = np.array([0.1, 0.2, 0.3]), np.asfortranarray(Rotation.from_euler("z", 0.3).as_matrix())
    expected = rotation.copy()
    state = Sigma7State(position, rotation, [0, 0, 1], np.float32([0.5, 0, 0]), 1, 0, 9, 4, 2)
    position[0] = 5.0
    rotation[0, 0] = 5.0
    assert state.position.tolist() == [0.1, 0.2, 0.3] and np.array_equal(state.rotation, expected)
    for array in (state.position, state.rotation, state.linear_velocity, state.angular_velocity):
        assert array.dtype == np.float64 and not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 1.0
    assert state.rotation.shape == (3, 3) and state.angular_velocity.tolist() == [0.5, 0, 0]
    assert type(state.gripper_angle) is float and type(state.timestamp) is float
    assert state.buttons is Buttons.PRESENCE | Buttons.GRIPPER and state.sequence == 4
    assert StreamDecoder().feed(encode_state(state)) == [state]
    assert state_payload(state)[:24] == struct.pack("<3d", 0.1, 0.2, 0.3)


@pytest.mark.parametrize("field, value, message", [
    ("position", [0.0, 0.1], r"position must have shape \(3,\), got \(2,\)"),
    ("rotation", np.eye(3).ravel(), r"rotation must have shape \(3, 3\), got \(9,\)"),
    ("linear_velocity", 0.5, r"linear_velocity must have shape \(3,\), got \(\)"),
    ("angular_velocity", ["a", "b", "c"], "could not convert"),
    ("buttons", 16, "button mask 0x10 sets bits other than the four Buttons"),
    ("buttons", -1, "button mask -0x1 sets bits"),
    ("gripper_angle", "wide", "could not convert"),
])
def test_a_state_refuses_what_is_not_one(field, value, message):
    fields = dict(position=[0, 0, 0], rotation=np.eye(3), linear_velocity=[0, 0, 0],
                  angular_velocity=[0, 0, 0], gripper_angle=0.0, gripper_velocity=0.0, buttons=0)
    fields[field] = value
    with pytest.raises(ValueError, match=message):
        Sigma7State(**fields)


def test_a_force_command_refuses_a_misshapen_torque_and_copies_its_arrays():
    force = np.array([1.0, 2.0, 3.0])
    cmd = ForceCommand(force, (0.1, 0.0, 0.0), 2, 3, 1)
    force[0] = 9.0
    assert cmd.force.tolist() == [1.0, 2.0, 3.0] and not cmd.torque.flags.writeable
    assert type(cmd.gripper_force) is float and cmd == ForceCommand([1, 2, 3], [0.1, 0, 0], 2.0, 3, 1.0)
    with pytest.raises(ValueError, match=r"torque must have shape \(3,\), got \(4,\)"):
        ForceCommand([0, 0, 0], [0, 0, 0, 0], 0.0)


def test_decoder_counters_and_annotations():
    decoder: StreamDecoder[Sigma7State] = StreamDecoder(FrameType.STATE)
    assert StreamDecoder[Sigma7State] is not None
    with pytest.raises(AttributeError):
        decoder.accepted = 5
    with pytest.raises(ValueError, match="STATE or FORCE frames, not <FrameType.AUTH_STATE: 129>"):
        StreamDecoder(FrameType.AUTH_STATE)
    assert StreamDecoder(FrameType.FORCE).feed(encode_force(random_force(np.random.default_rng(1)))) != []


def test_decoding_does_not_leak():
    rng = np.random.default_rng(2)
    frames = [encode_state(random_state(rng, i + 1, i * 1e-3)) for i in range(200)]
    bad = frames[0][:-1] + b"\0"
    decoder = StreamDecoder()

    def round_of_feeds() -> None:
        for frame in frames:
            decoder.feed(b"junk" + bad + frame)

    round_of_feeds()
    gc.collect()
    before = sys.getallocatedblocks()
    for _ in range(5):
        decoder.__init__()
        round_of_feeds()
    gc.collect()
    assert sys.getallocatedblocks() - before < 100  # 5,000 states decoded, none kept
    assert decoder.accepted == 200 and decoder.rejected["bad_crc"] == 200
