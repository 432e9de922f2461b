"""Suture geometry without the rig: the perpendicularity metric, the insertion pose, the needle's
passage and its transfers between the jaws (constructed poses, numbers in degrees and mm)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.scenarios import load_scenario
from harness.suture.metrics import perpendicularity_deg, surgeme_times, throw_times
from harness.suture.needle import Needle
from harness.suture.world import SutureWorld, rotation_x
from controller.paradigms import rotation_about
from controller.surgeme import Surgeme


@pytest.fixture(scope="module")
def world() -> SutureWorld:
    scenario = load_scenario("four-throw-suture")
    return SutureWorld(scenario.task, scenario.scene)


def _jaw_along(direction) -> np.ndarray:
    """A rotation whose z column (the jaw axis, the needle plane's normal) is `direction`."""
    z = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def test_perpendicularity_of_constructed_needle_poses():
    assert perpendicularity_deg(_jaw_along([-1, 0, 0])) == pytest.approx(0.0, abs=1e-9)
    assert perpendicularity_deg(_jaw_along([1, 0, 0])) == pytest.approx(0.0, abs=1e-9)  # the plane has no side
    assert perpendicularity_deg(_jaw_along([0, 1, 0])) == pytest.approx(90.0, abs=1e-9)  # plane along the wound
    assert perpendicularity_deg(_jaw_along([0, 0, 1])) == pytest.approx(90.0, abs=1e-9)  # plane flat on the skin
    tilted = rotation_about((0.0, 0.0, 1.0), math.radians(30.0)) @ _jaw_along([-1, 0, 0])
    assert perpendicularity_deg(tilted) == pytest.approx(30.0, abs=1e-9)
    pitched = rotation_about((0.0, 1.0, 0.0), math.radians(12.5)) @ _jaw_along([-1, 0, 0])
    assert perpendicularity_deg(pitched) == pytest.approx(12.5, abs=1e-9)
    # turning the needle about the wound axis (the push itself) keeps it perpendicular
    assert perpendicularity_deg(rotation_x(math.radians(70.0)) @ _jaw_along([-1, 0, 0])) == pytest.approx(0.0, abs=1e-9)


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_insertion_pose_puts_the_tip_on_the_entry_and_the_push_carries_it_to_the_exit(world):
    needle = world.needle
    assert 2 * needle.radius == pytest.approx(0.024)  # 1/2 circle, 24 mm chord
    assert np.linalg.norm(needle.tip - needle.back) == pytest.approx(0.024)
    for throw in world.throws:
        assert perpendicularity_deg(throw.R_insert) == pytest.approx(0.0, abs=1e-9)
        tip = throw.R_insert @ needle.tip + throw.grasp
        assert np.allclose(tip, throw.entry, atol=1e-12)
        R = rotation_x(world.passage_angle)
        pushed_tip = R @ (tip - throw.centre) + throw.centre
        assert np.allclose(pushed_tip, throw.exit, atol=1e-12)
        assert throw.exit[1] - throw.entry[1] == pytest.approx(0.020)  # 10 mm bite either side


def test_needle_passage_and_handoff_between_the_jaws(world):
    throw = world.throws[0]
    needle = Needle(world.needle, world.T_task_world, throw.entry)
    jaws = {1: 0.0, 2: 0.6}
    park2 = _pose(np.eye(3), world.to_world([0.0, 0.03, 0.03]))

    def psm1_at(angle: float) -> np.ndarray:
        R = rotation_x(angle)
        return world.T_world_task @ _pose(R @ throw.R_insert, R @ (throw.grasp - throw.centre) + throw.centre)

    needle.update(0.0, {1: psm1_at(-0.05), 2: park2}, jaws)
    assert needle.holder == 1 and not needle.inserted
    needle.update(0.1, {1: psm1_at(0.15), 2: park2}, jaws)
    assert needle.inserted and np.linalg.norm(needle.entry_point - throw.entry) < 0.002
    needle.update(0.2, {1: psm1_at(world.push_angle), 2: park2}, jaws)
    assert needle.emerged and abs(needle.exit_point[0] - throw.exit[0]) < 1e-6
    tip = needle.tip_world()
    # the CHENA opens: the tissue holds the needle where it is, whatever PSM1 does next
    needle.update(0.3, {1: psm1_at(world.push_angle), 2: park2}, {1: 0.6, 2: 0.6})
    assert needle.holder == 0 and np.allclose(needle.tip_world(), tip)
    needle.update(0.35, {1: psm1_at(0.0), 2: park2}, {1: 0.6, 2: 0.6})
    assert np.allclose(needle.tip_world(), tip)
    # PSM2 closes 6 mm from the tip: nothing; 2 mm from it: PSM2 has the needle
    needle.update(0.38, {1: psm1_at(0.0), 2: _pose(np.eye(3), tip + np.array([0.0, 0.006, 0.0]))}, {1: 0.6, 2: 0.0})
    assert needle.holder == 0
    at_tip = _pose(np.eye(3), tip + np.array([0.0, 0.002, 0.0]))
    needle.update(0.4, {1: psm1_at(0.0), 2: at_tip}, {1: 0.6, 2: 0.0})
    assert needle.holder == 2
    # the needle now follows PSM2's jaw; drawn 30 mm up it is out of the tissue
    lifted = at_tip.copy()
    lifted[:3, 3] += np.array([0.0, 0.01, 0.03])
    needle.update(0.5, {1: psm1_at(0.0), 2: lifted}, {1: 0.6, 2: 0.0})
    assert np.allclose(needle.tip_world(), tip + np.array([0.0, 0.01, 0.03]), atol=1e-9)
    assert needle.extracted
    # hand-off: PSM1 closes 10 mm away: nothing; closes at the grasp point, PSM2 opens: the CHENA has it
    grasp = needle.grasp_world()
    far = _pose(throw.R_insert, grasp + np.array([0.01, 0.0, 0.0]))
    needle.update(0.6, {1: far, 2: lifted}, {1: 0.0, 2: 0.6})
    assert needle.holder == 2
    near = _pose(world.R_world(throw.R_insert), grasp + np.array([0.0, 0.0, 0.002]))
    needle.update(0.7, {1: near, 2: lifted}, {1: 0.0, 2: 0.0})
    needle.update(0.8, {1: near, 2: lifted}, {1: 0.0, 2: 0.6})
    assert needle.holder == 1 and needle.events[-1].kind == "handed_off"
    assert np.allclose(needle.T_world_needle, near)  # seated in the CHENA's fixed pose
    kinds = [e.kind for e in needle.events]
    assert kinds == ["inserted", "emerged", "left_in_tissue", "grasped", "taken", "extracted", "grasped",
                     "handed_off"]


def test_a_stab_away_from_the_mark_is_not_the_passage(world):
    throw = world.throws[0]
    needle = Needle(world.needle, world.T_task_world, throw.entry)
    off = world.T_world_task @ _pose(throw.R_insert, throw.grasp + np.array([0.01, 0.0, -0.001]))
    needle.update(0.0, {1: off, 2: np.eye(4)}, {1: 0.0, 2: 0.6})
    assert not needle.inserted and needle.events[-1].kind == "stab"


def test_surgeme_and_throw_times_from_transitions():
    transitions = [(0.0, 1, Surgeme.POSITIONING), (2.0, 1, Surgeme.PUSH), (5.0, 1, Surgeme.PULL),
                   (6.0, 1, Surgeme.OTHER), (6.5, 1, Surgeme.HAND_OFF), (8.0, 2, Surgeme.POSITIONING)]
    times = surgeme_times(transitions, 9.0)
    assert times == {"Positioning": 3.0, "Push": 3.0, "Pull": 1.0, "Hand-off": 1.5, "Other": 0.5}
    assert throw_times(transitions, 9.0, 1) == [8.0]


def _push_view(world: SutureWorld, tip_height: float, inserted: bool):
    from harness.suture.operator import View

    entry = world.to_world(world.throws[0].entry)
    tip = entry + world.T_world_task[:3, 2] * tip_height
    tool = np.eye(4)
    tool[:3, 3] = tip + world.T_world_task[:3, 2] * 0.012
    return View(time=0.0, T_world_tool={1: tool, 2: np.eye(4)}, jaw={1: 0.0, 2: 0.6}, holder=1, needle_tip=tip,
                needle_grasp=tool[:3, 3], inserted=inserted, emerged=False, extracted=False)


@pytest.mark.parametrize("tip_height, inserted, stage", [(0.010, False, "position"), (0.0005, False, "push"),
                                                         (0.010, True, "push")])
def test_a_push_that_leaves_the_needle_out_of_the_tissue_goes_back_to_positioning(world, tip_height, inserted, stage):
    from harness.suture.skill import skill_level
    from harness.suture.operator import SutureOperator

    operator = SutureOperator(skill_level("novice"), world, np.eye(3), np.eye(3), 0.3, 1, seed=1,
                              hand_rotations={1: np.eye(3), 2: np.eye(3)})
    operator.step = 1  # throw 1, Push, after its first turn of the needle
    operator._enter(10.0)
    operator.phase = "pushing"
    operator.update(20.0, _push_view(world, tip_height, inserted))
    assert operator.stage == stage
    reverted = [(20.0, 1, Surgeme.POSITIONING)] if stage == "position" else []
    assert operator.transitions == [(0.0, 1, Surgeme.POSITIONING), *reverted]  # the step to Push was set by hand


def _tool_view(T_tool: np.ndarray):
    from harness.suture.operator import View

    return View(time=0.0, T_world_tool={1: T_tool, 2: np.eye(4)}, jaw={1: 0.0, 2: 0.6}, holder=1,
                needle_tip=T_tool[:3, 3], needle_grasp=T_tool[:3, 3], inserted=False, emerged=False, extracted=False)


@pytest.mark.parametrize("tool_moves", [False, True])
def test_an_operator_whose_tool_stays_still_while_the_hand_travels_turns_the_wrist_to_the_tool(world, tool_moves):
    """The wall-clock C-IAC suture's stall: after a master-link gap the supervisor holds the
    arm until the wrist matches the tool (5 deg), which C-IAC has turned meanwhile."""
    from harness.suture.hand import rotation_between
    from harness.suture.operator import SutureOperator
    from harness.suture.skill import skill_level

    operator = SutureOperator(skill_level("expert"), world, np.eye(3), np.eye(3), 0.3, 1, seed=1,
                              hand_rotations={1: np.eye(3), 2: np.eye(3)}, realigns=True)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotation_about((0.0, 0.0, 1.0), math.radians(20.0)), [0.01, 0.02, 0.05]
    hand = operator.hands[1]
    assert not operator._realign(1.0, _tool_view(T))  # the first view: nothing to compare with yet
    hand.move(1.0, 0.5, np.array([0.0, 0.003, 0.0]))  # 3 mm at the tool: 10 mm of hand travel
    later = T.copy()
    if tool_moves:
        later[:3, 3] += [0.0, 0.001, 0.0]  # the tool followed (1 mm): nothing to mend
    assert not operator._realign(2.0, _tool_view(later))  # 1 s still: not yet read as not following
    turned = operator._realign(3.0, _tool_view(later))
    assert turned is (not tool_moves) and operator.realignments == int(not tool_moves)
    _, before = rotation_between(np.eye(3), T[:3, :3])
    assert math.degrees(before) == pytest.approx(20.0)
    angles = []
    for k in range(1, 6):  # later decisions, each once the last turn is done, the tool as still
        operator._realign(3.0 + 3.0 * k, _tool_view(later))
        angles.append(math.degrees(rotation_between(hand.rotation_at(6.0 + 3.0 * k), T[:3, :3])[1]))
    if tool_moves:
        assert operator.realignments == 0 and angles == pytest.approx([20.0] * 5)
    else:  # the turns go on while the tool stays still, and bring the wrist within the dVRK's 5 deg
        assert operator.realignments == 6 and min(angles) < 5.0
