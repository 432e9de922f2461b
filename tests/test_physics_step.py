"""The PSM world's step on its own thread (harness/emulators/_physics_step.c) gives the inline step's results."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest

import harness.lockstep.rig as rig_module
from harness.emulators import _physics_step
from harness.emulators.psm import IDLE_SPIN, PsmWorld
from harness.emulators.pybullet_quiet import p
from harness.reaching.runner import run_scenario
from harness.scenarios import load_scenario

TARGETS = [0.3, -0.2, 0.12, 0.4, -0.3, 0.2, 0.5]


def _joints_after(world: PsmWorld, steps: int, beside: bool, turn: float = 0.0) -> list[tuple[float, ...]]:
    """Position control towards TARGETS, through the world's stepper (`beside`) or pybullet's own call."""
    for arm in (1, 2):
        if beside:
            world.command_positions(arm, TARGETS, [0.1] * 7, [1.0] * 7, [20.0] * 7)
        else:
            p.setJointMotorControlArray(world.bodies[arm], world.joint_indices[arm], p.POSITION_CONTROL,
                                        targetPositions=TARGETS, positionGains=[0.1] * 7, velocityGains=[1.0] * 7,
                                        forces=[20.0] * 7, physicsClientId=world.client)
    for _ in range(steps):
        if beside:
            world.start_step()
            if turn:
                time.sleep(turn)
            world.finish_step()
        else:
            world.step()
    return [tuple(s[:2]) for arm in (1, 2)
            for s in p.getJointStates(world.bodies[arm], world.joint_indices[arm], physicsClientId=world.client)]


@pytest.mark.parametrize("turn", [0.0, 0.002])
def test_the_thread_commands_and_steps_the_world_bit_for_bit_as_pybullet_does(turn):
    """Back to back, `finish_step` finds the thread asleep and steps itself; given its turn
    (a 2 ms sleep between start and finish) the thread steps: the same world either way."""
    with PsmWorld(step_thread_spin=0.0) as threaded, PsmWorld() as inline:
        assert threaded.steps_beside and not inline.steps_beside
        moved = _joints_after(threaded, 150, beside=True, turn=turn)
        assert moved == _joints_after(inline, 150, beside=False)
        stolen = threaded.stolen_steps
    assert abs(moved[0][0]) > 0.02  # the arm did move towards its 0.3 rad target
    assert stolen < 150 if turn else stolen > 0  # which side stepped


def test_a_step_must_be_finished_before_the_next_starts():
    with PsmWorld(step_thread_spin=0.0) as world:
        world.start_step()
        for _ in range(3):  # however long the step has been done, its `finish_step` comes first
            with pytest.raises(RuntimeError, match="not finished"):
                world.start_step()
            time.sleep(0.001)
        world.finish_step()
        world.start_step()  # a finished step lets the next one start
        world.finish_step()


def test_a_stepper_needs_a_client_handle():
    with pytest.raises(ValueError, match="null"):
        _physics_step.Stepper(0, ())


@pytest.mark.parametrize("spin, turn", [(0.0, 0.002), (0.0, 0.0), (None, 0.0)])
def test_the_world_reads_after_each_step_what_pybullet_reports(spin, turn):
    """Read by the thread (given its turn), by the tick stepping itself, and stepping inline."""
    with PsmWorld(step_thread_spin=spin) as world:
        _joints_after(world, 50, beside=True, turn=turn)
        for arm in (1, 2):
            body, joints = world.bodies[arm], world.joint_indices[arm]
            states = p.getJointStates(body, joints, physicsClientId=world.client)
            assert world.joint_states(arm) == tuple(tuple(s[k] for s in states) for k in (0, 1, 3))
            frame = p.getLinkState(body, world.tool_tip_index[arm], computeForwardKinematics=True,
                                   physicsClientId=world.client)[4:6]
            assert world.tool_tip(arm) == frame
        assert abs(world.joint_states(1)[0][0]) > 0.01 and abs(world.joint_states(1)[2][0]) > 0.0  # moved, under torque


def test_a_reset_is_read_at_once_and_nothing_is_read_during_a_step():
    with PsmWorld(step_thread_spin=0.0) as world:
        world.reset_joints(2, [0.2, -0.1, 0.12, 0.0, 0.0, 0.0, 0.3])
        assert world.joint_states(2)[0][:3] == (0.2, -0.1, 0.12)
        world.start_step()
        with pytest.raises(RuntimeError, match="under way"):
            world.joint_states(2)
        world.finish_step()
        assert world.joint_states(2)[0][2] == pytest.approx(0.12, abs=1e-3)


def test_a_stepper_refuses_a_malformed_watch_and_a_body_the_world_lacks():
    client = p.connect(p.DIRECT)  # an empty world
    try:
        handle = _physics_step.take_direct_handle()
        with pytest.raises(ValueError, match="differ in length"):
            _physics_step.Stepper(handle, [(0, (0, 1), 2, (7,), (6, 7))])
        with pytest.raises(ValueError, match="not in the world"):
            _physics_step.Stepper(handle, [(0, (0, 1), 2, (7, 8), (6, 7))])
    finally:
        p.disconnect(physicsClientId=client)


@pytest.mark.parametrize("beside", [True, False])
def test_a_run_gives_the_same_commands_with_the_step_beside_or_inline(beside, monkeypatch):
    threaded = []
    monkeypatch.setattr(rig_module, "_step_thread_spin", lambda feeds_camera: IDLE_SPIN if beside else None)
    original = rig_module.PsmWorld

    def spy(*args, **kwargs):
        world = original(*args, **kwargs)
        threaded.append(world.steps_beside)
        return world

    monkeypatch.setattr(rig_module, "PsmWorld", spy)
    scenario = load_scenario("target-reaching").model_copy(update={"time_limit": 2.0})
    with tempfile.TemporaryDirectory() as out:
        result = run_scenario(scenario, seed=1, out_dir=Path(out))
    assert threaded == [beside]
    assert result.commands == 3940
    # the digest of the inline step (pybullet's stepSimulation), the same for both
    assert result.command_digest == DIGEST_2S


#: target-reaching, seed 1, 2 s, computed at b4880a2, before the world had a thread
DIGEST_2S = "ad301a6431ef8f8f0332bc3fc25941220691e57f93f20e208cb401a984f05cad"


def test_a_job_pools_worker_steps_inline_and_beside_the_camera_the_thread_sleeps_between_steps(monkeypatch):
    assert rig_module._step_thread_spin(feeds_camera=False) == IDLE_SPIN
    assert rig_module._step_thread_spin(feeds_camera=True) == 0.0  # the camera process takes the core between steps
    monkeypatch.setattr(rig_module, "in_pool_worker", lambda: True)
    assert rig_module._step_thread_spin(feeds_camera=False) is None
