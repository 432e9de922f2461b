"""Sample sigma.7 messages shared by the sigma.7 tests (seeded, valid by construction: finite and within
firmware_io.sigma7_limits; no tests here)."""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from firmware_io import sigma7_limits as limits
from firmware_io.sigma7 import Buttons, ForceCommand, Sigma7State


def random_state(rng: np.random.Generator, sequence: int = 0, timestamp: float = 0.0) -> Sigma7State:
    return Sigma7State(
        position=rng.uniform(-0.1, 0.1, 3),
        rotation=Rotation.random(random_state=rng).as_matrix(),
        linear_velocity=rng.normal(0.0, 0.2, 3),
        angular_velocity=rng.normal(0.0, 1.0, 3),
        gripper_angle=rng.uniform(0.0, 0.5),
        gripper_velocity=rng.normal(0.0, 1.0),
        buttons=Buttons(int(rng.integers(16))),
        sequence=sequence,
        timestamp=timestamp,
    )


def random_force(rng: np.random.Generator, sequence: int = 0, timestamp: float = 0.0) -> ForceCommand:
    return ForceCommand(rng.normal(0, 2, 3), rng.normal(0, 0.1, 3), rng.normal(0, 1), sequence, timestamp)


def within(limit: float) -> st.SearchStrategy[float]:
    """Any float in [-limit, limit]: finite and inside a sigma.7 bound."""
    return st.floats(-limit, limit)


def vec3(limit: float) -> st.SearchStrategy[np.ndarray]:
    """3-vectors with each component within limit / 2, so their norm stays below `limit` too."""
    return st.lists(within(limit / 2), min_size=3, max_size=3).map(np.array)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
quaternion = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: float(np.linalg.norm(q)) > 0.1)

states = st.builds(
    Sigma7State,
    position=st.lists(within(limits.POSITION_LIMIT), min_size=3, max_size=3).map(np.array),
    rotation=quaternion.map(lambda q: Rotation.from_quat(q).as_matrix()),
    linear_velocity=vec3(limits.MAX_LINEAR_VELOCITY),
    angular_velocity=vec3(limits.MAX_ANGULAR_VELOCITY),
    gripper_angle=within(limits.GRIPPER_ANGLE_LIMIT),
    gripper_velocity=within(limits.MAX_GRIPPER_VELOCITY),
    buttons=st.integers(0, 15).map(Buttons),
    sequence=st.integers(0, 2**32 - 1),
    timestamp=finite,
)

forces = st.builds(ForceCommand, force=vec3(limits.MAX_FORCE), torque=vec3(limits.MAX_TORQUE),
                   gripper_force=within(limits.MAX_GRIPPER_FORCE),
                   sequence=st.integers(0, 2**32 - 1), timestamp=finite)


def assert_sane_state(state: Sigma7State) -> None:
    """What every decoded state must satisfy, whatever bytes it came from."""
    for array in (state.position, state.rotation, state.linear_velocity, state.angular_velocity):
        assert np.all(np.isfinite(array))
    assert np.isfinite([state.gripper_angle, state.gripper_velocity, state.timestamp]).all()
    assert np.linalg.norm(state.rotation.T @ state.rotation - np.eye(3)) < 1e-6
    assert np.linalg.det(state.rotation) > 0
    assert 0 <= int(state.buttons) <= 15
    values = [*state.position, *state.rotation.ravel(), *state.linear_velocity, *state.angular_velocity,
              state.gripper_angle, state.gripper_velocity]
    assert limits.state_violation(values) is None
