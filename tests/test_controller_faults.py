"""Controller-side detections on the simulated clock: each fault, its bound, its reaction.

The devices are in-process fakes (test_controller_faults_support); the master's bytes go
through the real sigma.7 decoder. Rig-level versions over TCP, CAN and pybullet are in
test_controller_faults_rig.py.
"""
import itertools
import math

import numpy as np
import pytest
from test_controller_faults_support import (
    PERIOD,
    Q0,
    Bed,
    engaged_bed,
    rotation_about_z,
)

from controller.rate_limit import JOINT_VELOCITY_LIMITS
from firmware_io.sigma7_frames import Buttons, Sigma7State, encode_state


def _setpoints_after(bed, t):
    return [values for time, values in bed.psm.setpoints if time > t]


def test_teleoperation_engages_only_with_the_master_within_5_degrees_of_the_tool():
    bed = Bed()
    bed.rotation = bed.aligned @ rotation_about_z(math.radians(8.0))
    bed.run(0.2)
    assert bed.state == "ALIGNING"
    held = bed.psm.q.copy()
    bed.hand = np.array([0.0, 0.02, 0.0])  # moving the misaligned hand does nothing
    bed.run(0.1)
    assert bed.psm.q == held
    bed.rotation = bed.aligned @ rotation_about_z(math.radians(4.0))
    now = bed.tick()
    engaged = bed.events("engaged")
    assert bed.state == "ENABLED" and engaged[0].time == now
    assert "4.0 deg" in engaged[0].reason
    assert [e.kind for e in bed.link.supervisor.events] == ["arm_enabled", "homed", "engaged"]


def test_clutch_and_absence_disengage_and_the_hand_must_align_again():
    bed = engaged_bed()
    bed.buttons = Buttons.PRESENCE | Buttons.CLUTCH
    bed.tick()
    assert bed.state == "ALIGNING" and bed.events("clutch")
    tip = bed.tip()
    bed.hand = np.array([0.02, 0.0, 0.0])
    bed.rotation = bed.aligned @ rotation_about_z(math.radians(20.0))  # turned while clutched
    bed.run(0.05)
    bed.buttons = Buttons.PRESENCE
    bed.run(0.05)
    assert bed.state == "ALIGNING" and np.allclose(bed.tip(), tip)
    bed.rotation = bed.aligned
    bed.tick()
    assert bed.state == "ENABLED"
    bed.buttons = Buttons(0)
    bed.tick()
    assert bed.state == "ALIGNING" and bed.events("absent")


def test_master_motion_moves_the_tool_by_the_scaled_increment():
    bed = engaged_bed()
    start = bed.tip()
    for _ in range(100):
        bed.hand = bed.hand + np.array([0.0, 0.0001, 0.0])
        bed.tick()
    bed.run(0.01)
    moved = bed.tip() - start
    expected = 0.3 * bed.link.mapping.R_psm_master @ np.array([0.0, 0.01, 0.0])
    np.testing.assert_allclose(moved, expected, atol=1e-6)
    assert bed.controller.events == []


def test_silent_master_holds_within_the_watchdog():
    bed = engaged_bed()
    last = bed.run(0.01)
    held = bed.psm.setpoints[-1][1]
    while bed.state == "ENABLED":
        now = bed.tick(stream=False)
    assert now - last == pytest.approx(0.031, abs=1e-9)  # first tick with an age beyond 30 ms
    bed.run(0.05, stream=False)
    assert all(values == held for values in _setpoints_after(bed, now))  # the setpoint is repeated


def test_repeated_integrity_rejects_hold_and_ordering_rejects_do_not():
    bed = engaged_bed()
    for _ in range(5):  # duplicates (a replayed frame) are refused, not a broken stream
        now = bed.clock.advance(PERIOD)
        frame = encode_state(bed.sample(now))
        bed.master.send(frame + frame)
        bed.controller.update(now, PERIOD)
    assert bed.master.decoder.rejected["duplicate_sequence"] == 5 and bed.state == "ENABLED"
    hits = []
    for k in range(20):
        now = bed.clock.advance(PERIOD)
        frame = bytearray(encode_state(bed.sample(now)))
        if k % 4 == 0:  # one in four frames with a CRC mismatch: 3 within 100 ms
            frame[-1] ^= 0xFF
            hits.append(now)
        bed.master.send(bytes(frame))
        bed.controller.update(now, PERIOD)
        if bed.state == "HOLD":
            break
    assert bed.master.decoder.rejected["bad_crc"] == 3
    assert bed.events("master_rejects")[0].time == hits[2]  # on the tick the third is read
    quiet = bed.clock.now()
    while bed.state != "ENABLED":
        bed.tick()
    # 100 ms without a reject: ALIGNING; the hand is aligned: ENABLED on the next tick
    assert bed.clock.now() - quiet == pytest.approx(0.102)


@pytest.mark.parametrize("bad", ["nan_position", "bent_rotation", "mirrored_rotation"])
def test_an_unchecked_bad_sample_is_refused_and_repeated_ones_hold(bad):
    bed = engaged_bed()
    held = bed.psm.setpoints[-1][1]
    position, rotation = bed.hand.copy(), bed.rotation.copy()
    if bad == "nan_position":
        position[1] = float("nan")
    elif bad == "bent_rotation":
        rotation = rotation * 1.01
    else:
        rotation = -rotation
    for k in range(3):
        now = bed.clock.advance(PERIOD)
        bed.master.deliver(Sigma7State(position, rotation, np.zeros(3), np.zeros(3), 0.3, 0.0, Buttons.PRESENCE,
                                       sequence=1000 + k, timestamp=now))
        bed.controller.update(now, PERIOD)
        assert bed.psm.setpoints[-1][1] == held
        assert all(map(math.isfinite, bed.psm.setpoints[-1][1]))
    refused = bed.events("refused")
    assert len(refused) == 1 and refused[0].time == pytest.approx(0.021)
    hold = bed.events("master_invalid")
    assert bed.state == "HOLD" and hold[0].time == pytest.approx(0.021)


def test_a_pose_jump_is_rate_limited_to_the_joint_velocity_bound_and_flagged():
    bed = engaged_bed()
    bed.hand = bed.hand + np.array([0.05, 0.05, 0.0])  # 50 mm in one sample: 21 mm at the tool
    before = len(bed.psm.setpoints)
    bed.run(0.3)
    steps = [b[1] for b in bed.psm.setpoints[before - 1:]]
    bounds = [v * PERIOD * (1 + 1e-9) for v in JOINT_VELOCITY_LIMITS]
    worst = max(abs(b[i] - a[i]) / bounds[i] for a, b in itertools.pairwise(steps) for i in range(6))
    assert 0.99 < worst <= 1.0  # the bound was reached and never exceeded
    limited = bed.events("rate_limited")
    assert len(limited) == 1 and limited[0].time == pytest.approx(0.021)
    assert bed.controller.repeats[(1, "rate_limited")] > 3
    expected = 0.3 * bed.link.mapping.R_psm_master @ np.array([0.05, 0.05, 0.0])
    start = bed.psm.setpoints[before - 1][1]
    from controller import kinematics
    moved = bed.tip() - kinematics.forward(np.array(start[:6]))[:3, 3]
    np.testing.assert_allclose(moved, expected, atol=1e-5)  # and then it got there


def test_an_overrun_period_still_bounds_the_step_by_two_nominal_periods():
    bed = engaged_bed()
    bed.hand = bed.hand + np.array([0.05, 0.0, 0.0])
    before = bed.psm.setpoints[-1][1]
    bed.tick(period=0.050)
    after = bed.psm.setpoints[-1][1]
    assert max(abs(b - a) / (v * 2 * PERIOD) for a, b, v in zip(before, after, JOINT_VELOCITY_LIMITS)) \
        == pytest.approx(1.0)
    overruns = bed.events("overrun")
    assert len(overruns) == 1 and overruns[0].arm == 0 and "50.00 ms" in overruns[0].detail


def test_consecutive_late_ticks_are_one_overrun_episode():
    bed = engaged_bed()
    for _ in range(3):
        bed.tick(period=0.0025)
    bed.run(0.005)
    bed.tick(period=0.0021)
    assert [e.time for e in bed.events("overrun")] == pytest.approx([0.0225, 0.0346])
    assert bed.controller.timing.overruns == 4
    bed.tick(period=0.0019)  # below twice nominal: not an overrun
    assert bed.controller.timing.overruns == 4


def _fault_and_silence(bed, knob) -> float:
    """Apply `knob`, tick until FAULT; the time of FAULT. Checks that nothing moves after it."""
    knob(bed)
    onset = bed.clock.now()
    for _ in range(500):
        now = bed.tick()
        if bed.state == "FAULT":
            break
    bed.run(0.2)
    assert bed.state == "FAULT"  # latched
    assert _setpoints_after(bed, now) == []
    assert [c for t, c in bed.psm.commands if t >= now] == ["DISABLE"]
    return now - onset


def test_missing_heartbeat_faults_after_the_timeout_and_nothing_moves_after():
    bed = engaged_bed()
    delay = _fault_and_silence(bed, lambda b: setattr(b.psm, "heartbeat", False))
    assert delay == pytest.approx(0.101)  # the first tick with an age beyond 100 ms
    assert bed.events("heartbeat_lost")


def test_boot_after_enabled_faults_on_the_tick_it_is_seen():
    bed = engaged_bed()
    delay = _fault_and_silence(bed, lambda b: setattr(b.psm, "robot_state", "BOOT"))
    assert delay == pytest.approx(0.001) and bed.events("psm_reboot")


def test_an_arm_that_disables_itself_faults():
    bed = engaged_bed()
    _fault_and_silence(bed, lambda b: setattr(b.psm, "robot_state", "DISABLED"))
    assert bed.events("psm_left_enabled")


def test_fault_frame_error_frame_and_bus_off_fault():
    for knob, kind, bound in (
        (lambda b: setattr(b.psm, "fault_code", "WATCHDOG"), "psm_fault", 0.001),
        (lambda b: setattr(b.psm, "bus_errors", b.psm.bus_errors + 1), "bus_error", 0.001),
        (lambda b: setattr(b.psm, "refuse_sends", True), "bus_off", 0.004),
    ):
        bed = engaged_bed()
        assert _fault_and_silence(bed, knob) == pytest.approx(bound), kind
        assert bed.events(kind), kind


def test_missing_joint_feedback_faults():
    bed = engaged_bed()
    assert _fault_and_silence(bed, lambda b: setattr(b.psm, "feedback", False)) == pytest.approx(0.101)
    assert bed.events("feedback_lost")


def test_tracking_error_beyond_the_dvrk_tolerance_faults_after_its_persistence():
    bed = engaged_bed()
    bed.psm.offset = [0.0, 0.0, 0.045, 0.0, 0.55, 0.0, 0.0]  # within 0.05 m and 0.6 rad: fine
    bed.run(0.1)
    assert bed.state == "ENABLED"
    delay = _fault_and_silence(bed, lambda b: setattr(b.psm, "offset", [0.51, 0, 0, 0, 0, 0, 0]))
    assert delay == pytest.approx(0.006)  # seen on the next tick, FAULT 5 ms later
    assert "outer_yaw tracking error 0.510 rad beyond 0.5 rad" in bed.events("tracking_error")[0].reason


def test_a_brief_tracking_excess_does_not_fault():
    bed = engaged_bed()
    bed.psm.offset = [0.0, 0.0, 0.06, 0.0, 0.0, 0.0, 0.0]
    bed.run(0.004)
    bed.psm.offset = [0.0] * 7
    bed.run(0.1)
    assert bed.state == "ENABLED"


def test_fault_is_held_until_reset_then_the_arm_enables_homes_and_aligns_again():
    bed = engaged_bed()
    _fault_and_silence(bed, lambda b: setattr(b.psm, "fault_code", "ESTOP"))
    bed.psm.robot_state = "DISABLED"  # the arm obeyed the DISABLE
    bed.run(0.5)
    assert bed.state == "FAULT"
    bed.controller.reset(1, bed.clock.now())
    bed.run(0.01)
    kinds = [e.kind for e in bed.link.supervisor.events]
    assert kinds[-5:] == ["psm_fault", "reset", "arm_enabled", "homed", "engaged"]
    assert bed.psm.fault_code is None


def test_a_target_outside_the_workspace_keeps_the_last_setpoint_and_reports():
    bed = engaged_bed()
    A = bed.link.mapping.R_psm_master
    from controller import kinematics
    tip = kinematics.forward(np.array(Q0[:6]))[:3, 3]
    # ask for the tip 30 mm from the RCM (the safe distance is 45 mm), in one sample
    bed.hand = A.T @ (tip / np.linalg.norm(tip) * 0.030 - tip) / 0.3
    before = len(bed.psm.setpoints)
    bed.run(0.5)
    failed = bed.events("ik_failed")
    assert len(failed) == 1 and "closer than the safe 45 mm" in failed[0].detail
    distances = [np.linalg.norm(kinematics.forward(np.array(v[:6]))[:3, 3]) for _, v in bed.psm.setpoints[before:]]
    assert min(distances) >= 0.045 - 1e-9  # the rate-limited approach stopped at the boundary
    assert bed.state == "ENABLED"


def test_a_gripper_beyond_the_jaw_limits_is_clamped_and_flagged():
    bed = engaged_bed()
    for _ in range(400):
        now = bed.clock.advance(PERIOD)
        bed.sequence += 1
        state = Sigma7State(bed.hand, bed.rotation, np.zeros(3), np.zeros(3), 2.5, 0.0, Buttons.PRESENCE,
                            sequence=bed.sequence, timestamp=now)
        bed.master.send(encode_state(state))
        bed.controller.update(now, PERIOD)
    assert bed.psm.setpoints[-1][1][6] == pytest.approx(1.396)
    clamped = bed.events("clamped")
    assert len(clamped) == 1 and clamped[0].time == pytest.approx(0.021)
