"""A still hand: the controller repeats the setpoint it solved instead of solving it again."""
from __future__ import annotations

import numpy as np
import pytest

from controller import kinematics
from controller.safety import SupervisorState
from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario


@pytest.fixture
def counted(monkeypatch):
    """kinematics.inverse, counting its calls per arm (told apart by the seed it is given)."""
    calls: list[np.ndarray] = []
    solve = kinematics.inverse

    def counting(pose, q_seed=None):
        calls.append(pose)
        return solve(pose, q_seed)

    monkeypatch.setattr(kinematics, "inverse", counting)
    return calls


def test_a_still_hand_keeps_its_setpoint_without_new_solves_and_a_moving_one_solves_every_tick(counted):
    scenario = load_scenario("target-reaching")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 2, joints)
    turned = aligned_hands(rig, joints)
    try:
        still = hand_state(np.array([0.001, 0.0, 0.0]), np.zeros(3), rotation=turned[2])
        sent_left = []
        hand = np.zeros(3)
        for tick in range(400):
            now = rig.clock.advance(scenario.period)
            hand = hand + np.array([0.01, 0.0, 0.0]) * scenario.period
            rig.tick(now, scenario.period, {1: hand_state(hand, np.zeros(3), rotation=turned[1]), 2: still})
            if tick >= 200:
                assert rig.controller.state(2) is SupervisorState.ENABLED
                left = rig.controller.links[2].command
                sent_left.append(np.append(left.q, left.jaw))
        solves = len(counted)
        engaged = {e.arm: e.time for e in rig.controller.safety_events() if e.kind == "engaged"}
        left_link = rig.controller.links[2]
        target = left_link.mapping.target(still.position, still.rotation)
        expected = kinematics.inverse(target, q_seed=left_link.command.q)
    finally:
        rig.close()
    assert np.array_equal(sent_left[0], sent_left[-1])  # the still arm's setpoint never changed
    np.testing.assert_array_equal(sent_left[-1][:6], expected)  # and it is what the IK gives
    # the moving arm solves on every tick from its engagement on; the still one once
    moving_ticks = round((0.400 - engaged[1]) / scenario.period) + 1
    assert solves == moving_ticks + 1
