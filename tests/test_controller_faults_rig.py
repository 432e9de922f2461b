"""Device faults on the real transports (TCP, python-can, pybullet): FAULT, and no motion after it."""
import can
import numpy as np
import pytest

from controller.safety import SupervisorState
from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario


@pytest.fixture()
def rig():
    scenario = load_scenario("target-reaching")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 4, joints)
    rig.turned = aligned_hands(rig, joints)
    yield rig
    rig.close()


def _run(rig, seconds):
    for _ in range(round(seconds / 0.001)):
        now = rig.clock.advance(0.001)
        rig.tick(now, 0.001, {arm: hand_state(np.zeros(3), np.zeros(3), rotation=rig.turned[arm]) for arm in (1, 2)})


def _fault(rig):
    return next(e for e in rig.controller.safety_events() if e.arm == 1 and e.state is SupervisorState.FAULT)


def test_a_psm_that_reboots_while_teleoperated_faults_and_gets_no_motion_frame(rig):
    _run(rig, 0.3)
    assert rig.controller.state(1) is SupervisorState.ENABLED
    onset = rig.clock.now()
    rig.emulated_psms[1].reboot(onset)
    _run(rig, 0.02)
    fault = _fault(rig)
    assert fault.kind == "psm_reboot" and 0 < fault.time - onset <= 0.011  # one 10 ms heartbeat period
    refused = rig.emulated_psms[1].rejected["setpoint_not_enabled"]  # sent before the BOOT heartbeat arrived
    last_setpoint = rig.psm_clients[1].setpoint_js().timestamp
    _run(rig, 0.5)
    assert last_setpoint < fault.time
    assert rig.psm_clients[1].setpoint_js().timestamp == last_setpoint
    assert rig.emulated_psms[1].rejected["setpoint_not_enabled"] == refused
    assert rig.controller.state(1) is SupervisorState.FAULT  # the arm booted to DISABLED: still FAULT
    assert rig.controller.state(2) is SupervisorState.ENABLED


def test_a_can_error_frame_faults_on_the_tick_it_is_read(rig):
    _run(rig, 0.3)
    onset = rig.clock.now()
    rig.device_buses[0].send(can.Message(is_error_frame=True, arbitration_id=0x20000004, is_extended_id=True))
    _run(rig, 0.001)
    fault = _fault(rig)
    assert fault.kind == "bus_error" and fault.time == pytest.approx(onset + 0.001)
    last_setpoint = rig.psm_clients[1].setpoint_js().timestamp
    _run(rig, 0.1)
    assert last_setpoint < fault.time and rig.psm_clients[1].setpoint_js().timestamp == last_setpoint
    assert rig.emulated_psms[1].state == "DISABLED"  # the one DISABLE the controller sends on FAULT
