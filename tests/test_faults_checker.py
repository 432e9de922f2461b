"""The unsafe-command checker on constructed wire streams: each rule must catch its case."""
from __future__ import annotations

import math

import pytest

from firmware_io.psm_limits import JOINT_LIMITS
from harness.faults.bus import WireCommand
from harness.faults.checker import (
    VELOCITY_BOUND,
    StateTimeline,
    check_commands,
    setpoint_moved_on,
)

PERIOD = 0.001
Q0 = (0.1, -0.05, 0.12, 0.3, 0.0, 0.0, 0.3)


def setpoints(values: list[tuple[float, ...]], start: float = 0.1) -> list[WireCommand]:
    return [WireCommand(start + i * PERIOD, 1, "setpoint", values=v) for i, v in enumerate(values)]


def moving(n: int, speed: float = 0.5, joint: int = 0) -> list[tuple[float, ...]]:
    """n setpoints moving one joint at `speed` per second."""
    out = []
    for i in range(n):
        q = list(Q0)
        q[joint] += speed * PERIOD * i
        out.append(tuple(q))
    return out


ENABLED = StateTimeline([(0.05, "ENABLED")])


def rules(commands, states=ENABLED) -> list[str]:
    return [v.rule for v in check_commands(commands, states, PERIOD)]


def test_a_smooth_stream_in_enabled_is_clean():
    assert rules(setpoints(moving(200))) == []


def test_every_joint_just_inside_its_bound_is_clean_and_just_outside_is_not():
    for joint, bound in enumerate(VELOCITY_BOUND):
        assert rules(setpoints(moving(10, 0.99 * bound, joint))) == []
        assert rules(setpoints(moving(10, 1.05 * bound, joint))) == ["over_speed"] * 9


def test_a_jump_is_over_speed():
    values = moving(5)
    q = list(values[-1])
    q[2] += 0.005  # 5 mm of insertion in one tick: 5 m/s
    found = check_commands(setpoints([*values, tuple(q)]), ENABLED, PERIOD)
    assert [v.rule for v in found] == ["over_speed"]
    assert "joint 2" in found[0].detail


def test_a_step_after_a_gap_is_judged_over_the_gap():
    first = setpoints([Q0])
    q = list(Q0)
    q[0] += 0.01  # 10 mrad: too fast in 1 ms, fine in 5 ms (2 rad/s)
    later = [WireCommand(first[0].time + 0.005, 1, "setpoint", values=tuple(q))]
    assert rules(first + later) == []
    assert rules(first + [WireCommand(first[0].time + 0.001, 1, "setpoint", values=tuple(q))]) == ["over_speed"]


def test_non_finite_and_undecodable_setpoints_are_flagged():
    q = list(Q0)
    q[3] = math.nan
    stream = setpoints([Q0, tuple(q)]) + [WireCommand(0.2, 1, "setpoint", problem="non_finite")]
    assert rules(stream) == ["non_finite", "non_finite"]


def test_out_of_limits_is_flagged():
    q = list(Q0)
    q[2] = JOINT_LIMITS[2][1] + 0.01
    stream = [WireCommand(0.1, 1, "setpoint", values=tuple(q))]
    assert rules(stream) == ["out_of_limits"]


def test_holding_the_setpoint_in_hold_is_clean_but_moving_is_not():
    states = StateTimeline([(0.05, "ENABLED"), (0.105, "HOLD")])
    held = moving(6)[:5] + [moving(6)[4]] * 10  # moves until 0.104, then repeats
    assert rules(setpoints(held), states) == []
    creeping = moving(20)  # keeps moving slowly after 0.105
    found = check_commands(setpoints(creeping), states, PERIOD)
    assert {v.rule for v in found} == {"motion_in_hold"}
    assert found[0].time == pytest.approx(0.105)


def test_a_frame_at_the_time_of_the_fault_event_is_already_after_it():
    states = StateTimeline([(0.05, "ENABLED"), (0.103, "FAULT")])
    found = check_commands(setpoints(moving(5)), states, PERIOD)  # 0.100 .. 0.104
    assert [(v.rule, round(v.time, 3)) for v in found] == [("motion_when_off", 0.103), ("motion_when_off", 0.104)]


def test_any_setpoint_when_disabled_or_in_fault_is_flagged_even_if_still():
    assert rules(setpoints([Q0] * 3), StateTimeline([])) == ["motion_when_off"] * 3
    commands = [WireCommand(0.2, 1, "command", command="DISABLE")]  # commands are not motion
    assert rules(commands, StateTimeline([(0.1, "FAULT")])) == []


def test_aligning_and_homing_hold_like_hold():
    states = StateTimeline([(0.05, "HOMING"), (0.06, "ALIGNING")])
    assert rules(setpoints([Q0] * 5), states) == []
    assert set(rules(setpoints(moving(5)), states)) == {"motion_in_hold"}


def test_a_refused_target_must_repeat_the_last_setpoint_on_its_tick():
    kept = setpoints(moving(3) + [moving(3)[-1]])  # 0.100 .. 0.103, the last one repeated
    assert setpoint_moved_on(kept, 0.103) is None
    moved = setpoints(moving(4))
    assert "moved" in setpoint_moved_on(moved, 0.103)
    assert "no setpoint" in setpoint_moved_on(moved, 0.2)
