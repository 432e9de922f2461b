"""The supervisor alone: every row of its transition table, driven with ArmHealth by hand."""
import math

import pytest

from controller.safety import ArmHealth, ArmSupervisor
from controller.safety import SupervisorState as S
from firmware_io.psm_bus import PsmHealth
from firmware_io.sigma7 import MasterHealth


def _healthy(**changes) -> ArmHealth:
    """A healthy, aligned, homed arm with `changes` set on the snapshot that holds each name."""
    h = ArmHealth(MasterHealth(age=0.0), PsmHealth(robot_state="ENABLED", heartbeat_age=0.0, state_age=0.0),
                  present=True, alignment=0.0, homed=True)
    for name, value in changes.items():
        setattr(next(part for part in (h, h.master, h.psm) if hasattr(part, name)), name, value)
    return h


def _walk(supervisor, *steps):
    """(time, health) steps; the states after each."""
    return [supervisor.evaluate(t, h) for t, h in steps]


def test_the_ordinary_path_enables_homes_aligns_and_engages():
    sup = ArmSupervisor(1)
    states = _walk(sup, (0.000, _healthy(robot_state="DISABLED", homed=False)),
                   (0.001, _healthy(homed=False)), (0.002, _healthy()), (0.003, _healthy(alignment=0.1)),
                   (0.004, _healthy(alignment=math.radians(4.9))))
    assert states == [S.DISABLED, S.HOMING, S.ALIGNING, S.ALIGNING, S.ENABLED]
    assert [(e.time, e.kind) for e in sup.events] == [(0.001, "arm_enabled"), (0.002, "homed"), (0.004, "engaged")]


def _enabled(**kwargs) -> ArmSupervisor:
    sup = ArmSupervisor(1, **kwargs)
    _walk(sup, (0.0, _healthy(homed=False)), (0.001, _healthy()), (0.002, _healthy()))
    assert sup.state is S.ENABLED
    return sup


@pytest.mark.parametrize("change, kind", [
    ({"clutch": True}, "clutch"), ({"present": False}, "absent"),
])
def test_clutch_and_absence_go_back_to_aligning(change, kind):
    sup = _enabled()
    assert sup.evaluate(0.003, _healthy(**change)) is S.ALIGNING and sup.events[-1].kind == kind
    assert sup.evaluate(0.004, _healthy(alignment=0.2)) is S.ALIGNING  # must align again
    assert sup.evaluate(0.005, _healthy()) is S.ENABLED


@pytest.mark.parametrize("change, kind", [
    ({"age": 0.031}, "master_silent"), ({"master_valid": False}, "master_invalid"),
])
def test_a_silent_or_invalid_master_holds_and_comes_back_through_aligning(change, kind):
    sup = _enabled()
    assert sup.evaluate(0.003, _healthy(**change)) is S.HOLD and sup.events[-1].kind == kind
    assert _walk(sup, (0.004, _healthy()), (0.005, _healthy())) == [S.ALIGNING, S.ENABLED]


def test_a_master_never_heard_from_keeps_aligning_waiting():
    sup = ArmSupervisor(1)
    _walk(sup, (0.0, _healthy(homed=False, age=math.inf)), (0.001, _healthy(age=math.inf)))
    assert sup.evaluate(0.002, _healthy(age=math.inf, present=False)) is S.ALIGNING


def test_three_integrity_rejects_within_100_ms_hold_until_100_ms_without_one():
    sup = _enabled()
    assert sup.evaluate(0.010, _healthy(integrity_rejects=1)) is S.ENABLED
    assert sup.evaluate(0.060, _healthy(integrity_rejects=2)) is S.ENABLED
    assert sup.evaluate(0.115, _healthy(integrity_rejects=3)) is S.ENABLED  # the first is 105 ms old
    assert sup.evaluate(0.120, _healthy(integrity_rejects=4)) is S.HOLD
    assert sup.evaluate(0.220, _healthy(integrity_rejects=4)) is S.HOLD
    assert sup.evaluate(0.2201, _healthy(integrity_rejects=4)) is S.ALIGNING
    # a reconnect restarts the decoder's counters: 2 after 4 is two new rejects
    assert sup.evaluate(0.230, _healthy(integrity_rejects=2)) is S.ENABLED
    assert sup.evaluate(0.231, _healthy(integrity_rejects=3)) is S.HOLD


@pytest.mark.parametrize("change, kind", [
    ({"fault_code": "TRACKING_ERROR", "fault_time": 0.003}, "psm_fault"),
    ({"bus_errors": 1}, "bus_error"),
    ({"heartbeat_age": 0.101}, "heartbeat_lost"),
    ({"robot_state": "BOOT"}, "psm_reboot"),
    ({"robot_state": "DISABLED"}, "psm_left_enabled"),
    ({"robot_state": "FAULT"}, "psm_left_enabled"),
    ({"state_age": 0.101}, "feedback_lost"),
])
def test_every_device_fault_latches_until_reset(change, kind):
    sup = _enabled()
    assert sup.evaluate(0.003, _healthy(**change)) is S.FAULT and sup.events[-1].kind == kind
    assert all(sup.evaluate(0.004 + k * 0.1, _healthy(**change)) is S.FAULT for k in range(3))
    assert all(sup.evaluate(1.0 + k * 0.1, _healthy(bus_errors=change.get("bus_errors", 0))) is S.FAULT
               for k in range(3))  # nothing recovers by itself, not even a healthy arm
    sup.reset(2.0)
    assert sup.state is S.DISABLED and sup.events[-1].kind == "reset"
    # after the reset the counters are rebased: the old error frame does not fault again
    assert sup.evaluate(2.001, _healthy(bus_errors=change.get("bus_errors", 0), homed=False)) is S.HOMING


def test_bus_off_faults_after_three_ticks_of_refused_sends():
    sup = _enabled()
    states = _walk(sup, *((0.003 + k * 0.001, _healthy(send_errors=k + 1)) for k in range(3)))
    assert states == [S.ENABLED, S.ENABLED, S.FAULT] and sup.events[-1].kind == "bus_off"
    sup2 = _enabled()  # a refused send now and then is not a bus-off
    assert _walk(sup2, (0.003, _healthy(send_errors=1)), (0.004, _healthy(send_errors=1)),
                 (0.005, _healthy(send_errors=2)), (0.006, _healthy(send_errors=2))) == [S.ENABLED] * 4


def test_a_fault_frame_faults_even_a_disabled_arm_and_its_reset_acknowledges_it():
    sup = ArmSupervisor(1)
    fault = {"robot_state": "DISABLED", "fault_code": "ESTOP", "fault_time": 0.0, "homed": False}
    assert sup.evaluate(0.0, _healthy(**fault)) is S.FAULT and sup.events[-1].kind == "psm_fault"
    sup.reset(0.5)
    # the client keeps the acknowledged code until the next ENABLE: it must not fault again
    assert sup.evaluate(0.501, _healthy(**fault)) is S.DISABLED
    assert sup.evaluate(0.502, _healthy(homed=False)) is S.HOMING
    # a new FAULT frame after the reset does
    assert sup.evaluate(0.503, _healthy(fault_code="POWER", fault_time=0.503, homed=False)) is S.FAULT


def test_controller_detections_latch_fault_with_their_kind():
    sup = _enabled()
    sup.fault(0.003, "tracking_error", "outer_yaw tracking error")
    assert sup.evaluate(0.004, _healthy()) is S.FAULT
    assert (sup.events[-1].kind, sup.events[-1].reason) == ("tracking_error", "outer_yaw tracking error")


def test_bad_settings_are_refused_with_their_name():
    with pytest.raises(ValueError, match="align_tolerance"):
        ArmSupervisor(1, align_tolerance=-1.0)
    with pytest.raises(ValueError, match="reject_limit"):
        ArmSupervisor(1, reject_limit=0)
