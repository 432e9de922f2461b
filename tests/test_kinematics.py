"""Kinematics against an independent product of the DH table, and inverse round trips."""
import math

import numpy as np
import pytest

from controller.kinematics import (
    DH_TABLE, JOINT_LIMITS, JOINT_NAMES, SAFE_DISTANCE, TOOL_TIP_OFFSET, KinematicsError, check_limits, forward,
    inverse,
)


def _link(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    rot_x = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
    trans_x = np.eye(4); trans_x[0, 3] = a
    rot_z = np.array([[ct, -st, 0, 0], [st, ct, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    trans_z = np.eye(4); trans_z[2, 3] = d
    return rot_x @ trans_x @ rot_z @ trans_z


def reference_forward(q: np.ndarray) -> np.ndarray:
    """The plain chain product, written straight from DESIGN.md's table."""
    T = np.eye(4)
    for i, (alpha, a, d, offset) in enumerate(DH_TABLE):
        if i == 2:
            T = T @ _link(alpha, a, offset, d + q[i])
        else:
            T = T @ _link(alpha, a, q[i] + offset, d)
    return T @ TOOL_TIP_OFFSET


def random_configurations(n: int, seed: int, min_insertion: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = JOINT_LIMITS[:, 0].copy(), JOINT_LIMITS[:, 1].copy()
    lo[2] = max(lo[2], min_insertion)
    return rng.uniform(lo, hi, size=(n, 6))


def test_forward_matches_the_dh_product():
    for q in random_configurations(500, seed=1):
        np.testing.assert_allclose(forward(q), reference_forward(q), atol=1e-12)


def test_home_tip_sits_above_the_rcm_and_insertion_moves_along_minus_z():
    home = forward(np.zeros(6))
    np.testing.assert_allclose(home[:3, 3], [0.0, 0.0, 0.0065], atol=1e-12)
    inserted = forward(np.array([0, 0, 0.1, 0, 0, 0.0]))
    np.testing.assert_allclose(inserted[:3, 3] - home[:3, 3], [0.0, 0.0, -0.1], atol=1e-12)


def test_inverse_round_trip_within_a_micrometre():
    worst = 0.0
    for q in random_configurations(2000, seed=2, min_insertion=0.06):
        T = forward(q)
        q_back = inverse(T, q_seed=q)
        T_back = forward(q_back)
        worst = max(worst, float(np.abs(T_back - T).max()))
        np.testing.assert_allclose(q_back, q, atol=1e-7)
    assert worst < 1e-9


def test_inverse_refuses_poses_near_the_rcm():
    T = forward(np.array([0.1, 0.1, 0.03, 0.0, 0.0, 0.0]))
    with pytest.raises(KinematicsError, match="safe 45 mm"):
        inverse(T)
    assert np.linalg.norm(T[:3, 3]) < SAFE_DISTANCE


def test_inverse_refuses_poses_outside_the_joint_limits():
    T = forward(np.array([0.0, 0.0, 0.15, 0.0, 0.0, 0.0]))
    T[:3, 3] = [0.0, 0.2, -0.05]  # needs about 76 degrees of pitch, limit is 53
    with pytest.raises(KinematicsError, match="outer_pitch"):
        inverse(T)


def test_inverse_refuses_non_finite_poses():
    T = forward(np.array([0.0, 0.0, 0.15, 0.0, 0.0, 0.0]))
    T[0, 3] = math.nan
    with pytest.raises(KinematicsError, match="finite"):
        inverse(T)


@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_inverse_refuses_any_non_finite_element_and_malformed_poses(bad):
    T = forward(np.array([0.0, 0.0, 0.15, 0.0, 0.0, 0.0]))
    for i in range(4):
        for j in range(4):
            P = T.copy()
            P[i, j] = bad
            with pytest.raises(KinematicsError, match="finite 4x4"):
                inverse(P)
    for malformed in (np.eye(3), T[:3], T.ravel(), np.zeros((4, 4, 1))):
        with pytest.raises(KinematicsError, match="finite 4x4"):
            inverse(malformed)
    assert issubclass(KinematicsError, ValueError)


def test_the_compiled_solver_takes_what_numpy_would_convert():
    q = np.array([0.2, -0.3, 0.12, 4.0, 0.5, -0.4])
    T = forward(q)
    np.testing.assert_array_equal(forward(q.tolist()), T)
    np.testing.assert_array_equal(forward(np.append(q, 0.3)), T)  # a 7th value (the jaw) is ignored
    np.testing.assert_array_equal(forward(np.repeat(q, 2)[::2]), T)  # a strided view
    assert forward(q).shape == (4, 4) and forward(q).dtype == np.float64
    solved = inverse(T, q_seed=q)
    np.testing.assert_array_equal(inverse(T.tolist(), q.tolist()), solved)
    np.testing.assert_array_equal(inverse(np.asfortranarray(T), q_seed=q), solved)
    np.testing.assert_array_equal(inverse(T.astype(np.float32).astype(np.float64), q_seed=q),
                                  inverse(T.astype(np.float32), q_seed=q))
    assert solved.shape == (6,) and abs(solved[3] - 4.0) < 1e-9  # roll kept on the seed's turn
    assert abs(inverse(T, q_seed=np.zeros(6))[3] - (4.0 - 2 * math.pi)) < 1e-9
    with pytest.raises(ValueError, match="at least 6"):
        forward(q[:5])
    with pytest.raises(TypeError):
        inverse(T, q, q)


def test_check_limits_names_the_first_joint_outside_the_shared_limits():
    inside = JOINT_LIMITS.mean(axis=1)
    check_limits(inside)
    for i, name in enumerate(JOINT_NAMES):
        q = inside.copy()
        q[i] = JOINT_LIMITS[i, 1] + 1e-6
        lo, hi = JOINT_LIMITS[i].tolist()
        with pytest.raises(KinematicsError) as error:
            check_limits(q)
        assert str(error.value) == f"{name} = {q[i]:.6g} outside its limits [{lo}, {hi}]"
    q = inside.copy()
    q[5] = math.nan
    with pytest.raises(KinematicsError, match="outer_wrist_yaw = nan"):
        check_limits(q)


def test_the_rotation_between_two_poses_is_scipys_rotation_vector():
    from scipy.spatial.transform import Rotation

    from controller._kinematics import rotation_vector_between

    rng = np.random.default_rng(5)
    worst = 0.0
    for k in range(3000):  # small turns (the series), large ones, near half a turn, every Markley branch
        step = (rng.normal(size=3) * 1e-4, rng.normal(size=3), None)[k % 3]
        if step is None:
            axis = rng.normal(size=3)
            step = axis / np.linalg.norm(axis) * (math.pi - 1e-6)
        T0, T1 = np.eye(4), np.eye(4)
        T0[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T1[:3, :3] = Rotation.from_rotvec(step).as_matrix() @ T0[:3, :3]
        T1[:3, 3] = rng.normal(size=3)  # translations play no part
        got = rotation_vector_between(T1, T0)
        worst = max(worst, float(np.abs(got - Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).as_rotvec()).max()))
    assert worst < 1e-13


def test_what_is_not_a_rotation_gives_nan_which_the_recogniser_refuses():
    from controller._kinematics import rotation_vector_between

    stretched, mirrored, broken = np.eye(4), np.diag([-1.0, 1.0, 1.0, 1.0]), np.eye(4)
    stretched[0, 0] = 1.01
    broken[1, 2] = np.inf
    for T in (stretched, mirrored, broken):
        assert np.isnan(rotation_vector_between(T, np.eye(4))).all()
    with pytest.raises(ValueError, match="4x4"):
        rotation_vector_between(np.eye(3), np.eye(4))
