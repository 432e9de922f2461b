"""The compiled joint checks: the same index, sentence and numbers as the rule they state."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_io.psm_limits import (
    JAW_LIMITS,
    JOINT_LIMITS,
    JOINT_NAMES,
    LIMIT_SLACK,
    TRACKING_TOLERANCE,
    limit_violation,
    tracking_violation,
)


def _rule(q, jaw):
    """The rule in plain Python: the first value outside [lo - slack, hi + slack] or NaN."""
    bounds = [*JOINT_LIMITS.tolist(), list(JAW_LIMITS)]
    for i, (name, value) in enumerate(zip((*JOINT_NAMES, "jaw"), [*list(q)[:6], jaw])):
        lo, hi = bounds[i]
        if not lo - LIMIT_SLACK <= value <= hi + LIMIT_SLACK:
            return i, f"{name} = {value!r} outside [{lo}, {hi}]"
    return None


_VALUE = st.one_of(st.floats(-6.0, 6.0), st.sampled_from([math.nan, math.inf, -math.inf, 0.24 + 1e-6, 0.24 + 2e-6,
                                                           -1.5883 - 1e-6, 1e300]))


@settings(max_examples=500, deadline=None, derandomize=True)
@given(q=st.lists(_VALUE, min_size=6, max_size=7), jaw=_VALUE)
def test_limit_violation_is_the_rule(q, jaw):
    assert limit_violation(q, jaw) == _rule(q, jaw)
    assert limit_violation(tuple(q), jaw) == _rule(q, jaw)


def test_limit_violation_takes_arrays_and_reads_only_six_joints():
    q = JOINT_LIMITS.mean(axis=1)
    assert limit_violation(q, 0.0) is None
    assert limit_violation([*q.tolist(), 99.0], 0.0) is None  # a frame's seventh value (the jaw) is not a joint
    assert limit_violation(q, 1.5) == (6, "jaw = 1.5 outside [-0.698, 1.396]")
    q[2] = -0.5
    assert limit_violation(q.tolist(), 0.0) == (2, "outer_insertion = -0.5 outside [0.0, 0.24]")


@settings(max_examples=300, deadline=None, derandomize=True)
@given(setpoint=st.lists(_VALUE, min_size=7, max_size=7), measured=st.lists(_VALUE, min_size=7, max_size=7))
def test_tracking_violation_is_the_first_joint_beyond_its_tolerance(setpoint, measured):
    expected = None
    for i, tolerance in enumerate(TRACKING_TOLERANCE.tolist()):
        error = abs(setpoint[i] - measured[i])
        if error > tolerance:
            expected = (i, error)
            break
    got = tracking_violation(setpoint, measured)
    assert (got is None and expected is None) or (got[0] == expected[0] and np.array_equal(got[1], expected[1],
                                                                                           equal_nan=True))
