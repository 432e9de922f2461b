"""The compiled servo arithmetic (controller._servo_math) through the classes that use it:
the teleoperation target against its numpy formula, the rate limiter's clipping and the
tracking monitor's first excess, with the non-finite cases."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.rate_limit import JAW_VELOCITY_LIMIT, JOINT_VELOCITY_LIMITS, RateLimiter
from controller.teleop import R_CAMERA_MASTER, TeleopMapping
from controller.tracking import TrackingMonitor
from firmware_io.psm_limits import TRACKING_TOLERANCE


def test_teleop_target_is_the_incremental_mapping_to_a_few_ulps():
    rng = np.random.default_rng(3)
    for k in range(200):
        R_pc = Rotation.random(random_state=k).as_matrix()
        mapping = TeleopMapping(R_pc, scale=0.3)
        tool = np.eye(4)
        tool[:3, :3], tool[:3, 3] = Rotation.random(random_state=1000 + k).as_matrix(), rng.normal(0, 0.1, 3)
        p_ref, R_ref = rng.normal(0, 0.05, 3), Rotation.random(random_state=2000 + k).as_matrix()
        mapping.engage(p_ref, R_ref, tool)
        p_m, R_m = rng.normal(0, 0.05, 3), Rotation.random(random_state=3000 + k).as_matrix()
        A = R_pc @ R_CAMERA_MASTER
        expected = np.eye(4)
        expected[:3, 3] = tool[:3, 3] + 0.3 * A @ (p_m - p_ref)
        expected[:3, :3] = A @ (R_m @ R_ref.T) @ A.T @ tool[:3, :3]
        T = mapping.target(p_m, R_m)
        assert T.shape == (4, 4) and T.dtype == np.float64
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_allclose(T, expected, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(mapping.target(p_m.tolist(), R_m.tolist()), T)
    mapping.disengage()
    with pytest.raises(RuntimeError, match="not engaged"):
        mapping.target(p_m, R_m)


def test_teleop_target_carries_a_non_finite_master_pose_into_the_target():
    mapping = TeleopMapping(np.eye(3))
    mapping.engage(np.zeros(3), np.eye(3), np.eye(4))
    T = mapping.target(np.array([math.nan, 0.0, 0.0]), np.eye(3))
    assert not np.isfinite(T[:3, 3]).all() and np.isfinite(T[:3, :3]).all()  # the IK then refuses it


def test_rate_limiter_clips_each_joint_and_reports_the_worst_one_but_not_the_jaw():
    limiter = RateLimiter()
    previous = [0.1, -0.2, 0.12, 0.3, 0.2, -0.1, 0.5]
    steps = [v * 0.001 for v in (*JOINT_VELOCITY_LIMITS, JAW_VELOCITY_LIMIT)]
    within = [p + 0.5 * s for p, s in zip(previous, steps)]
    out, joint = limiter.limit(previous, within, 0.001)
    assert out is within and joint is None
    wanted = list(within)
    wanted[1] = previous[1] - 3 * steps[1]  # 3 bounds
    wanted[4] = previous[4] + 5 * steps[4]  # 5 bounds: the worst
    wanted[6] = previous[6] + 50 * steps[6]  # the jaw catches up silently
    out, joint = limiter.limit(previous, wanted, 0.001)
    assert joint == 4 and out is not wanted and wanted[4] == previous[4] + 5 * steps[4]
    assert out[1] == previous[1] - steps[1] and out[4] == previous[4] + steps[4] and out[6] == previous[6] + steps[6]
    assert [out[i] for i in (0, 2, 3, 5)] == [within[i] for i in (0, 2, 3, 5)]
    # a stalled loop licenses at most two nominal periods; a negative period none
    out, joint = limiter.limit(previous, wanted, 1.0)
    assert out[4] == previous[4] + JOINT_VELOCITY_LIMITS[4] * 0.002 and joint == 4
    out, joint = limiter.limit(previous, within, -1.0)
    assert out == previous and joint == 0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_rate_limiter_holds_a_non_finite_joint_at_its_previous_value(bad):
    limiter = RateLimiter()
    previous = [0.1, -0.2, 0.12, 0.3, 0.2, -0.1, 0.5]
    for i in range(7):
        wanted = list(previous)
        wanted[i] = bad
        out, joint = limiter.limit(previous, wanted, 0.001)
        assert all(math.isfinite(v) for v in out) and joint == (i if i < 6 else None)
        step = (*JOINT_VELOCITY_LIMITS, JAW_VELOCITY_LIMIT)[i] * 0.001
        assert out[i] == (previous[i] if math.isnan(bad) else previous[i] + math.copysign(step, bad))


def test_tracking_monitor_reports_the_first_joint_beyond_its_tolerance_once_it_persists():
    monitor = TrackingMonitor()
    setpoint = [0.1, -0.2, 0.12, 0.3, 0.2, -0.1, 0.5]  # the jaw (7th) is not checked
    measured = [s + 0.9 * t for s, t in zip(setpoint, TRACKING_TOLERANCE.tolist())]
    assert monitor.check(0.0, setpoint, measured) is None
    measured[2], measured[5] = setpoint[2] + 0.06, math.nan
    assert monitor.check(0.010, setpoint, measured) is None  # younger than 5 ms
    assert monitor.check(0.0149, setpoint, measured) is None
    assert monitor.check(0.016, setpoint, measured) == \
        "outer_insertion tracking error 0.060 m beyond 0.05 m for 6 ms"
    measured[2] = setpoint[2]
    assert monitor.check(0.017, setpoint, measured) == "outer_wrist_yaw tracking error nan rad beyond 0.6 rad for 7 ms"
    assert monitor.check(0.018, setpoint, setpoint[:6]) is None  # fine again: the clock restarts
    assert monitor.check(0.019, setpoint, measured) is None
