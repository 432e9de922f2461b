"""controller.kinematics.forward against the pybullet arm built from the generated URDF.

The URDF is generated from its own transcription of the DESIGN.md DH table, so this
compares two independent readings of it, through pybullet's own link-state code.
"""
from __future__ import annotations

import numpy as np
import pytest

import controller.kinematics as kinematics
from firmware_io.psm_limits import JAW_LIMITS, JOINT_LIMITS
from harness.emulators.psm import PsmWorld
from harness.emulators.pybullet_quiet import p
from harness.emulators.psm_urdf import JAW_LINK, psm_urdf


@pytest.fixture(scope="module")
def world():
    w = PsmWorld(gravity=False)
    yield w
    w.close()


def _pose(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.reshape(p.getMatrixFromQuaternion(quat), (3, 3))
    T[:3, 3] = pos
    return T


@pytest.mark.parametrize("arm", [1, 2])
def test_forward_matches_pybullet_tool_tip_for_200_random_configurations(world, arm):
    rng = np.random.default_rng(20 + arm)
    body, joints, cid = world.bodies[arm], world.joint_indices[arm], world.client
    T_base_world = np.linalg.inv(world.scene.T_world_psm(arm))
    worst_position = worst_rotation = 0.0
    for _ in range(200):
        q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
        jaw = rng.uniform(*JAW_LIMITS)
        for index, value in zip(joints, [*q, jaw]):
            p.resetJointState(body, index, value, 0.0, physicsClientId=cid)
        state = p.getLinkState(body, world.tool_tip_index[arm], computeForwardKinematics=True, physicsClientId=cid)
        T_pb = T_base_world @ _pose(state[4], state[5])
        T_fk = kinematics.forward(q)
        worst_position = max(worst_position, float(np.abs(T_pb[:3, 3] - T_fk[:3, 3]).max()))
        worst_rotation = max(worst_rotation, float(np.abs(T_pb[:3, :3] - T_fk[:3, :3]).max()))
    assert worst_position < 1e-6
    assert worst_rotation < 1e-6


def test_urdf_limits_are_the_bus_limits(world):
    infos = [p.getJointInfo(world.bodies[1], j, physicsClientId=world.client) for j in world.joint_indices[1]]
    np.testing.assert_array_equal([info[8:10] for info in infos[:6]], JOINT_LIMITS)
    assert infos[6][8:10] == JAW_LIMITS
    assert [info[2] for info in infos] == [p.JOINT_REVOLUTE] * 2 + [p.JOINT_PRISMATIC] + [p.JOINT_REVOLUTE] * 4


def test_jaw_opens_about_the_tool_tip_x_axis(world):
    body, joints, cid = world.bodies[2], world.joint_indices[2], world.client
    for index, value in zip(joints, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.8]):
        p.resetJointState(body, index, value, 0.0, physicsClientId=cid)
    jaw_index = next(j for j in range(p.getNumJoints(body, physicsClientId=cid))
                     if p.getJointInfo(body, j, physicsClientId=cid)[12].decode() == JAW_LINK)
    tip = _pose(*p.getLinkState(body, world.tool_tip_index[2], computeForwardKinematics=True, physicsClientId=cid)[4:6])
    jaw = _pose(*p.getLinkState(body, jaw_index, computeForwardKinematics=True, physicsClientId=cid)[4:6])
    # the jaw turns about the wrist-yaw axis (-x of the tool tip); its blade leaves the tip's z by the angle
    np.testing.assert_allclose(jaw[:3, 2], -tip[:3, 0], atol=1e-6)
    assert float(jaw[:3, 1] @ tip[:3, 2]) == pytest.approx(np.cos(0.8), abs=1e-6)
    np.testing.assert_allclose(jaw[:3, 3], tip[:3, 3], atol=1e-6)
    assert psm_urdf().count("<joint ") == 8
