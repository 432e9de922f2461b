"""The PSM joint bus: psm.dbc layout, codec round trips, and PsmClient's handling of bad traffic."""
from __future__ import annotations

import math
import struct

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_io.clock import SimulatedClock
from firmware_io.psm_bus import PsmClient, PsmNotReady
from firmware_io.psm_codec import (
    BUS_JOINTS,
    CommandFrame,
    FaultFrame,
    HeartbeatFrame,
    PsmCodec,
    SetpointFrame,
    StateFrame,
    load_database,
)
from firmware_io.psm_limits import JAW_LIMITS, JOINT_LIMITS

FD_LENGTHS = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64}
Q_MID = JOINT_LIMITS.mean(axis=1) + np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])


def f32(values):
    return tuple(float(np.float32(v)) for v in values)


@pytest.fixture
def pair(request):
    """A client on a virtual bus and a raw peer bus on the same channel (unique per test)."""
    channel = f"bus-{request.node.nodeid}"
    peer, mine = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    clock = SimulatedClock()
    client = PsmClient(mine, 1, clock)
    yield client, peer, clock
    peer.shutdown()
    mine.shutdown()


def test_dbc_frames_are_fd_standard_ids_per_arm_with_valid_lengths():
    db = load_database()
    assert len(db.messages) == 10
    for msg in db.messages:
        arm = int(msg.name[3])
        assert msg.is_fd and not msg.is_extended_frame
        assert msg.frame_id & 0xF00 == 0x100 * arm
        assert msg.length in FD_LENGTHS
    state = db.get_message_by_name("PSM2_STATE")
    assert state.length == 64 and sum(s.is_float and s.length == 32 for s in state.signals) == 14


@pytest.mark.parametrize("arm", [1, 2])
def test_setpoint_and_state_round_trip_to_float32(arm):
    codec = PsmCodec(arm)
    rng = np.random.default_rng(arm)
    for sequence in (0, 1, 65535, 65536 + 7):
        position, velocity = rng.normal(size=7).tolist(), rng.normal(size=7).tolist()
        sp = codec.decode(codec.setpoint(sequence, position))
        assert sp == SetpointFrame(sequence & 0xFFFF, f32(position))
        msg = codec.state(sequence, position, velocity)
        assert msg.is_fd and len(msg.data) == 64 and msg.arbitration_id == 0x100 * arm + 0x20
        assert codec.decode(msg) == StateFrame(sequence & 0xFFFF, f32(position), f32(velocity))


def test_heartbeat_command_and_fault_round_trip_every_enum_value():
    codec = PsmCodec(2)
    assert codec.robot_states == ("BOOT", "DISABLED", "ENABLED", "FAULT")
    for counter, state in enumerate(codec.robot_states):
        assert codec.decode(codec.heartbeat(counter + 254, state)) == HeartbeatFrame((counter + 254) & 0xFF, state)
    for seq, command in enumerate(("ENABLE", "DISABLE", "ESTOP")):
        assert codec.decode(codec.command(seq, command)) == CommandFrame(seq, command)
    assert set(codec.fault_codes) >= {"TRACKING_ERROR", "JOINT_LIMIT", "WATCHDOG", "POWER", "BAD_SETPOINT", "ESTOP"}
    for joint, code in enumerate(codec.fault_codes):
        assert codec.decode(codec.fault(code, joint, 0.25 * joint)) == FaultFrame(code, joint, 0.25 * joint)
        assert codec.decode(codec.fault(code)) == FaultFrame(code, None, 0.0)


def _raw(frame_id, data, **kw):
    return can.Message(arbitration_id=frame_id, data=data, is_fd=True, is_extended_id=kw.pop("ext", False), **kw)


def test_decode_rejects_by_reason_and_ignores_the_other_arm():
    codec = PsmCodec(1)
    nan_state = struct.pack("<H14f", 1, *([0.0] * 6), math.nan, *([0.0] * 7)) + bytes(6)
    bad_state = bytes([1, 0, 0, 0, 0, 0, 0, 0]) + bytes(56)
    assert codec.decode(_raw(0x120, bytes(63))) == "bad_length"
    assert codec.decode(_raw(0x120, nan_state)) == "non_finite"
    assert codec.decode(_raw(0x120, struct.pack("<H14f", 1, *([0.0] * 13), math.inf) + bytes(6))) == "non_finite"
    assert codec.decode(_raw(0x130, bytes([1, 9]) + bytes(6))) == "bad_enum"
    assert codec.decode(_raw(0x100, bytes([1, 0, 0]) + bytes(5))) == "bad_enum"  # command 0 means nothing
    assert codec.decode(_raw(0x7FF, bytes(8))) == "unknown_id"
    assert codec.decode(_raw(0x120, bytes(64), ext=True)) == "unknown_id"
    assert codec.decode(_raw(0x130, bytes(8), is_remote_frame=True)) == "remote_frame"
    assert codec.decode(_raw(0x220, bad_state)) is None  # PSM2's STATE on a shared bus
    assert codec.decode(_raw(0x101, bytes([77, 200]) + struct.pack("<f", math.nan) + bytes(2))) == FaultFrame(
        "UNKNOWN_77", None, None
    )


def test_client_before_any_frame(pair):
    client, _, _ = pair
    assert client.heartbeat_age() == math.inf and client.state_age() == math.inf
    assert client.robot_state is None and client.fault_code is None
    with pytest.raises(PsmNotReady):
        client.measured_js()
    with pytest.raises(PsmNotReady):
        client.measured_jp()
    with pytest.raises(PsmNotReady):
        client.setpoint_js()
    with pytest.raises(PsmNotReady, match="kinematics"):
        client.measured_cp()


def test_client_takes_state_and_heartbeat_with_the_injected_time(pair):
    client, peer, clock = pair
    codec = PsmCodec(1)
    position, velocity = [0.1, -0.2, 0.15, 0.3, -0.4, 0.5, 0.6], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    clock.advance(0.25)
    peer.send(codec.state(9, position, velocity))
    peer.send(codec.heartbeat(3, "ENABLED"))
    client.poll()
    js = client.measured_js()
    np.testing.assert_array_equal(js.position, f32(position)[:6])
    np.testing.assert_array_equal(js.velocity, f32(velocity)[:6])
    assert (js.jaw, js.jaw_velocity, js.timestamp) == (f32(position)[6], 7.0, 0.25)
    jp = client.measured_jp()  # the same numbers as plain floats, jaw last
    assert all(type(v) is float for v in jp) and list(jp) == [*js.position.tolist(), js.jaw]
    assert client.robot_state == "ENABLED"
    clock.advance(0.004)
    assert client.heartbeat_age() == pytest.approx(0.004) and client.state_age() == pytest.approx(0.004)
    h = client.health()  # both ages at one instant
    assert (h.heartbeat_age, h.state_age) == (client.heartbeat_age(), client.state_age())


def test_client_counts_stale_sequences_frozen_heartbeats_error_frames_and_foreign_commands(pair):
    client, peer, clock = pair
    codec = PsmCodec(1)
    for seq in (10, 11, 11, 5, 12):
        peer.send(codec.state(seq, [float(seq)] * 7, [0.0] * 7))
    for counter in (1, 2, 2):
        peer.send(codec.heartbeat(counter, "DISABLED"))
    peer.send(can.Message(is_error_frame=True))
    peer.send(codec.command(1, "ENABLE"))  # someone else commanding this arm
    peer.send(codec.fault("WATCHDOG", None, 0.031))
    client.poll()
    assert client.measured_js().jaw == 12.0
    assert client.rejected == {"stale_sequence": 2, "stale_heartbeat": 1, "unexpected_frame": 1}
    assert client.bus_errors == 1
    assert client.fault_code == "WATCHDOG" and client.fault.value == pytest.approx(0.031)
    # a rebooted PSM restarts its numbering; its BOOT heartbeat tells the client so
    peer.send(codec.heartbeat(0, "BOOT"))
    peer.send(codec.state(1, [0.5] * 7, [0.0] * 7))
    client.poll()
    assert client.measured_js().jaw == 0.5 and client.robot_state == "BOOT"


def test_servo_jp_refuses_bad_targets_before_the_bus(pair):
    client, peer, _ = pair
    bad = [
        (np.full(6, math.nan), 0.0, "outer_yaw"),
        (Q_MID + [0.0, 0.0, 0.0, 0.0, 0.0, math.inf], 0.0, "outer_wrist_yaw"),
        (Q_MID + [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], 0.0, "outer_pitch"),
        (Q_MID - [0.0, 0.0, 0.3, 0.0, 0.0, 0.0], 0.0, "outer_insertion"),
        (Q_MID, JAW_LIMITS[1] + 0.01, "jaw"),
        (Q_MID, math.nan, "jaw"),
    ]
    for q, jaw, name in bad:
        with pytest.raises(ValueError, match=name):
            client.servo_jp(q, jaw)
    with pytest.raises(ValueError, match="shape"):
        client.servo_jp(np.zeros(7), 0.0)
    assert peer.recv(timeout=0) is None
    client.servo_jp(Q_MID, 0.2)
    frame = PsmCodec(1).decode(peer.recv(timeout=0))
    assert frame == SetpointFrame(1, f32([*Q_MID, 0.2]))
    sp = client.setpoint_js()
    np.testing.assert_array_equal(sp.position, Q_MID)
    assert sp.jaw == 0.2 and not sp.velocity.any()


def test_commands_carry_increasing_sequence_numbers(pair):
    client, peer, _ = pair
    client.enable()
    client.disable()
    client.estop()
    codec = PsmCodec(1)
    frames = [codec.decode(peer.recv(timeout=0)) for _ in range(3)]
    assert frames == [CommandFrame(1, "ENABLE"), CommandFrame(2, "DISABLE"), CommandFrame(3, "ESTOP")]


class _RefusingBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="refusing")

    def send(self, msg, timeout=None):
        raise can.CanOperationError("bus off")

    def _recv_internal(self, timeout):
        return None, False


def test_send_failures_are_counted_not_raised():
    bus = _RefusingBus()
    client = PsmClient(bus, 2, SimulatedClock())
    client.servo_jp(Q_MID, 0.0)
    client.estop()
    assert client.send_errors == 2
    bus.shutdown()


def test_a_broken_bus_is_counted_on_every_poll_not_raised():
    """What was received before the link broke stays; each poll of the dead bus counts one recv_error."""
    peer, mine = can.Bus(interface="virtual", channel="broken-bus"), can.Bus(interface="virtual", channel="broken-bus")
    client = PsmClient(mine, 1, SimulatedClock())
    peer.send(PsmCodec(1).heartbeat(1, "ENABLED"))
    client.poll()
    mine.shutdown()  # python-can refuses every recv of a closed bus (CanOperationError)
    client.poll()
    client.poll()
    assert client.rejected == {"recv_error": 2} and client.robot_state == "ENABLED"
    peer.shutdown()


_KNOWN_IDS = [m.frame_id for m in load_database().messages]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    frames=st.lists(
        st.tuples(st.sampled_from(_KNOWN_IDS + [0x7FF, 0x0]), st.binary(min_size=0, max_size=64)),
        min_size=1, max_size=20,
    )
)
def test_client_swallows_arbitrary_frames_and_keeps_finite_state(frames):
    """Random payloads on every id: poll never raises, and any state it keeps is finite."""
    channel = "fuzz-psm-client"
    peer, mine = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    try:
        client = PsmClient(mine, 1, SimulatedClock())
        for frame_id, data in frames:
            peer.send(can.Message(arbitration_id=frame_id, data=data, is_fd=True, is_extended_id=False))
        client.poll()
        if client.state_age() < math.inf:
            js = client.measured_js()
            assert np.isfinite(js.position).all() and np.isfinite(js.velocity).all()
            assert math.isfinite(js.jaw) and math.isfinite(js.jaw_velocity)
        assert client.robot_state in (None, *PsmCodec(1).robot_states)
    finally:
        peer.shutdown()
        mine.shutdown()


def test_bus_joint_order_matches_the_limits_table():
    assert BUS_JOINTS[:6] == ("outer_yaw", "outer_pitch", "outer_insertion", "outer_roll",
                              "outer_wrist_pitch", "outer_wrist_yaw")
    assert BUS_JOINTS[6] == "jaw"
