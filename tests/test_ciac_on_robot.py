"""C-IAC's promises measured on the emulated robot (ground truth from pybullet)."""
import numpy as np
import pytest

from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import LinearRampConfidence
from controller.surgeme import Surgeme
from controller.teleop import R_CAMERA_MASTER
from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario


class _Constant:
    def __init__(self, surgeme):
        self.surgeme = surgeme

    def current(self, now):
        return self.surgeme


def _drift_along_wound(controller: str, drift: float = 0.010, lam_max: float = 0.8) -> float:
    """Tool displacement along task x when the hand asks for `drift` along it, in Push."""
    scenario = load_scenario("target-reaching")
    start = _to_world(scenario, scenario.task.start)
    joints = _start_joints(scenario, start)
    rig = build_rig(scenario, 5, joints)
    turned = aligned_hands(rig, joints)  # the operator aligns the master with the tool to engage
    try:
        if controller == "ciac":
            x_j = scenario.task.start[0]
            config = CiacConfig(entry_points=((x_j, scenario.task.start[1], 0.0),),
                                workspace_lo=(-0.03, -0.06, -0.01), workspace_hi=(0.12, 0.06, 0.06),
                                positioning_height=0.004, handoff_height=0.02, pull_height=0.01,
                                L2=2.0, lead=0.05, frame_timeout=None)
            T_psm_task = np.linalg.inv(scenario.scene.T_world_psm(1)) @ scenario.scene.T_world_task
            rig.controller.assistance[1] = CiacAssistance(
                CiacBlender(config, LinearRampConfidence(0.1, lam_max)), T_psm_task, _Constant(Surgeme.PUSH),
                rig.controller.links[1].mapping)
        R_world_hand = scenario.scene.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        hand_step = R_world_hand.T @ np.array([drift, 0.0, 0.0]) / scenario.controller.scale
        hand = np.zeros(3)
        period = scenario.period

        def run(seconds, velocity=np.zeros(3)):
            nonlocal hand
            for _ in range(round(seconds / period)):
                now = rig.clock.advance(period)
                hand = hand + velocity * period
                rig.tick(now, period, {1: hand_state(hand, velocity, rotation=turned[1]),
                                       2: hand_state(np.zeros(3), np.zeros(3), rotation=turned[2])})

        run(0.6)
        before = rig.T_world_tip(1)[:3, 3].copy()
        run(1.0, hand_step / 1.0)  # a slow drift over one second
        run(1.0)  # settle
        return float(rig.T_world_tip(1)[0, 3] - before[0])
    finally:
        rig.close()


def test_push_reduces_drift_along_the_wound_by_one_minus_lambda():
    traditional = _drift_along_wound("traditional")
    ciac = _drift_along_wound("ciac")
    assert traditional == pytest.approx(0.010, rel=0.03)
    # Push holds x at x_j with lambda_x = 0.8: the deviation is (1 - 0.8) of the drift
    assert ciac / traditional == pytest.approx(1 - 0.8, rel=0.10)


def test_clutch_holds_the_arm_while_ciac_keeps_its_tick():
    scenario = load_scenario("target-reaching")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 6, joints)
    turned = aligned_hands(rig, joints)
    try:
        config = CiacConfig(entry_points=((scenario.task.start[0], scenario.task.start[1], 0.0),),
                            workspace_lo=(-0.03, -0.06, -0.01), workspace_hi=(0.12, 0.06, 0.06),
                            positioning_height=0.004, handoff_height=0.02, pull_height=0.01, frame_timeout=None)
        T_psm_task = np.linalg.inv(scenario.scene.T_world_psm(1)) @ scenario.scene.T_world_task
        assist = CiacAssistance(CiacBlender(config, LinearRampConfidence(0.1, 0.8)), T_psm_task,
                                _Constant(Surgeme.PUSH), rig.controller.links[1].mapping)
        rig.controller.assistance[1] = assist
        period, hand = scenario.period, np.zeros(3)
        for clutch, seconds in ((False, 0.5), (True, 0.3)):
            for _ in range(round(seconds / period)):
                now = rig.clock.advance(period)
                hand = hand + np.array([0.0, 0.02, 0.0]) * period
                rig.tick(now, period, {1: hand_state(hand, np.zeros(3), clutch=clutch, rotation=turned[1]),
                                       2: hand_state(np.zeros(3), np.zeros(3), rotation=turned[2])})
            if not clutch:
                q_before = rig.emulated_psms[1].true_joint_positions().copy()
        record = assist.record()
        assert record["t"] == pytest.approx(rig.clock.now())  # stepped on the last (clutched) tick
        assert "clutch" in record["flags"] and record["lambda_axis"] == [0.0, 0.0, 0.0]
        # the clutch holds: the arm barely settles (servo lag) while the hand keeps moving
        moved = np.abs(rig.emulated_psms[1].true_joint_positions() - q_before).max()
        assert moved < 2e-3, moved  # unclutched, the hand's 6 mm would move the tool 1.8 mm
    finally:
        rig.close()
