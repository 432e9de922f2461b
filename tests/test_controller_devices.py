"""The device contract: what the controller reads of a master and a PSM is what `HapticDevice`
and `PsmJoints` declare; the real clients and the unit-test fakes satisfy both, and their
`health()` snapshots hold what the supervisor judges."""
from __future__ import annotations

import math

import can
import numpy as np
import pytest

from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.safety import SupervisorState
from firmware_io.clock import SimulatedClock
from firmware_io.psm_bus import PsmClient, PsmJoints
from firmware_io.psm_codec import PsmCodec
from firmware_io.sigma7 import HapticDevice, Sigma7Client, integrity_rejects
from firmware_io.sigma7_frames import Buttons
from harness.emulators.sigma7 import settle
from harness.fuzzing.controller_bed import ControllerBed
from harness.lockstep.rig import aim_joints
from test_controller_faults_support import FakeMaster, FakePsm

ARM = 1


def members(protocol: type) -> set[str]:
    """The names a protocol declares: its annotated attributes, methods and properties."""
    return set(protocol.__annotations__) | {name for name in vars(protocol) if not name.startswith("_")}


class Recording:
    """A device as the controller sees it, noting every name the controller reads of it."""

    def __init__(self, device: object) -> None:
        self._device, self.read = device, set()

    def __getattr__(self, name: str):
        self.read.add(name)
        return getattr(self._device, name)


def test_the_protocols_declare_what_the_lab_clients_and_the_fakes_have():
    assert members(HapticDevice) == {"latest", "poll", "age", "health", "stale", "send_force"}
    assert members(PsmJoints) == {"robot_state", "poll", "health", "heartbeat_age", "measured_js", "measured_jp",
                                  "measured_cp", "servo_jp", "enable", "disable"}
    clock = SimulatedClock()
    bus = can.Bus(interface="virtual", channel="device-contract", fd=True)
    try:
        assert isinstance(Sigma7Client("127.0.0.1", 1, clock), HapticDevice)
        assert isinstance(PsmClient(bus, ARM, clock, kinematics=kinematics), PsmJoints)
    finally:
        bus.shutdown()
    assert isinstance(FakeMaster(clock), HapticDevice) and isinstance(FakePsm(clock), PsmJoints)
    assert not isinstance(object(), HapticDevice) and not isinstance(FakeMaster(clock), PsmJoints)


def test_the_controller_reads_of_its_devices_only_what_the_protocols_declare():
    """The whole path on the real clients (enable, home, align, engage, servo, a PSM fault, the
    DISABLE after it), every read of a device recorded."""
    bed = ControllerBed({ARM: aim_joints(np.array([0.0, 0.0, -0.12]))})
    try:
        link = bed.links[ARM]
        client = link.master
        link.master, link.psm = master, psm = Recording(client), Recording(link.psm)
        states = []
        for tick in range(80):
            now = bed.clock.advance(0.001)
            R = aligned_master_rotation(link.mapping.R_psm_master,
                                        kinematics.forward(np.array(bed.psms[ARM].position[:6])))
            x = 0.0 if tick < 50 else 0.0002 * (tick - 50)
            bed.masters[ARM].send(bed.masters[ARM].state(
                now, [x, 0.0, 0.0, *R.ravel().tolist(), *[0.0] * 6, 0.3, 0.0], int(Buttons.PRESENCE)))
            settle(client, bed.masters[ARM])
            if tick == 70:
                bed.psms[ARM].fault("POWER")
            bed.psms[ARM].publish(now)
            bed.controller.update(now, 0.001)
            bed.psms[ARM].receive(now)
            states.append(bed.controller.state(ARM))
        assert SupervisorState.ENABLED in states and states[-1] is SupervisorState.FAULT
        assert bed.psms[ARM].commands[-1][1] == "DISABLE"
        assert {"poll", "latest", "health"} <= master.read <= members(HapticDevice), master.read
        assert {"poll", "health", "measured_jp", "servo_jp", "enable", "disable"} \
            <= psm.read <= members(PsmJoints), psm.read
    finally:
        bed.close()


def test_a_psm_health_snapshot_is_the_clients_state_refreshed_in_place():
    clock = SimulatedClock()
    peer = can.Bus(interface="virtual", channel="device-health", fd=True)
    mine = can.Bus(interface="virtual", channel="device-health", fd=True)
    try:
        client, codec = PsmClient(mine, ARM, clock), PsmCodec(ARM)
        h = client.health()
        assert (h.robot_state, h.fault_code, h.fault_time, h.heartbeat_age, h.state_age) == (
            None, None, -math.inf, math.inf, math.inf)
        clock.advance(0.25)
        peer.send(codec.heartbeat(1, "ENABLED"))
        peer.send(codec.state(1, [0.1] * 7, [0.0] * 7))
        peer.send(can.Message(is_error_frame=True))
        client.poll()
        clock.advance(0.003)
        peer.send(codec.fault("WATCHDOG", None, 0.031))
        client.poll()
        clock.advance(0.002)
        assert client.health() is h  # one object, refreshed: nothing allocated per tick
        assert (h.robot_state, h.fault_code, h.fault_time, h.bus_errors, h.send_errors) == (
            "FAULT", "WATCHDOG", 0.253, 1, 0)
        assert (h.heartbeat_age, h.state_age) == pytest.approx((0.005, 0.005))
        client.enable()  # clears the fault
        assert (client.health().fault_code, h.fault_time) == (None, -math.inf)
    finally:
        peer.shutdown()
        mine.shutdown()


def test_a_master_health_snapshot_counts_only_the_rejects_of_a_broken_stream():
    clock = SimulatedClock()
    master = FakeMaster(clock)
    master.decoder.rejected.update({"bad_crc": 2, "non_finite": 1, "duplicate_sequence": 5, "old_sequence": 4,
                                    "stale_timestamp": 3})
    assert integrity_rejects(master.decoder.rejected) == 3
    client = Sigma7Client("127.0.0.1", 1, clock)
    client.decoder.rejected.update(master.decoder.rejected)
    h = client.health()
    assert (h.age, h.integrity_rejects) == (math.inf, 3) and client.health() is h
