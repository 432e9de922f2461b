"""A PSM STATE whose joints leave psm_limits reaches the controller, which faults on it.

The bus decoder passes any finite STATE (harness/fuzzing/bus_reference.py is its oracle),
so the range check of measured joints is the controller's: homing takes the measured
joints as the setpoint only if `psm_limits.limit_violation` finds nothing, else the arm
faults (`bad_feedback`) and no motion frame goes on the bus.
"""
from __future__ import annotations

import numpy as np
import pytest

from controller.safety import SupervisorState
from firmware_io.sigma7_frames import Buttons
from harness.fuzzing.controller_bed import ControllerBed
from harness.lockstep.rig import aim_joints

ARM = 1


@pytest.mark.parametrize("joint, amount, name", [(2, -0.5, "outer_insertion"), (0, 3.0e30, "outer_yaw"), (6, 2.0, "jaw")],
                         ids=["insertion", "yaw_3e30", "jaw"])
def test_a_measured_joint_beyond_its_limit_faults_the_arm_with_no_motion(joint, amount, name):
    bed = ControllerBed({ARM: aim_joints(np.array([0.0, 0.0, -0.12]))})
    try:
        bed.psms[ARM].push(joint, amount)
        setpoints = []
        for _ in range(60):
            now = bed.clock.now() + 0.001
            hand = bed.masters[ARM].state(now, [0.0, 0.0, 0.0, *np.eye(3).ravel().tolist(), *[0.0] * 6, 0.3, 0.0],
                                          int(Buttons.PRESENCE))
            setpoints += bed.tick(0.001, {ARM: hand})[ARM]
        assert bed.controller.state(ARM) is SupervisorState.FAULT
        reasons = [e.reason for e in bed.controller.safety_events()]
        assert reasons[0] == "arm enabled" and reasons[1].startswith(f"PSM1 measured {name} = "), reasons
        assert "outside" in reasons[1] and len(reasons) == 2
        assert setpoints == []
    finally:
        bed.close()
