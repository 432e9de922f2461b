"""The rig runs the same on python-can's `virtual` bus and on the lock-step bus (harness side)."""
from __future__ import annotations

import numpy as np

from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario


def _drive(bus_interface: str) -> tuple[np.ndarray, np.ndarray]:
    """Every joint setpoint the controller sent and every true joint position, 0.6 s of a moving hand."""
    scenario = load_scenario("target-reaching")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 5, joints, bus_interface)
    turned = aligned_hands(rig, joints)
    commands, joints = [], []
    try:
        hand = np.zeros(3)
        for tick in range(600):
            now = rig.clock.advance(scenario.period)
            if tick > 200:
                hand = hand + np.array([0.02, -0.01, 0.005]) * scenario.period
            rig.tick(now, scenario.period, {1: hand_state(hand, np.zeros(3), rotation=turned[1]),
                                            2: hand_state(np.zeros(3), np.zeros(3), rotation=turned[2])})
            link = rig.controller.links[1]
            if link.command is not None:
                commands.append(np.append(link.command.q, link.command.jaw))
            joints.append(rig.emulated_psms[1].true_joint_positions())
    finally:
        rig.close()
    return np.array(commands), np.array(joints)


def test_virtual_and_lockstep_buses_give_the_same_run_bit_for_bit():
    commands_virtual, joints_virtual = _drive("virtual")
    commands_lockstep, joints_lockstep = _drive("ciac-lockstep")
    assert len(commands_virtual) > 300
    moved = np.abs(commands_virtual[-1, :3] - commands_virtual[0, :3]).max()
    assert moved > 1e-3  # the hand moved the arm: the comparison is not of a still arm
    np.testing.assert_array_equal(commands_virtual, commands_lockstep)
    np.testing.assert_array_equal(joints_virtual, joints_lockstep)
