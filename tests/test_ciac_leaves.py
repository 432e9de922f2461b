"""C-IAC's compiled leaves (controller._servo_math): finite3, clip3 and toward3 against the Python
they replaced, bit for bit, with the non-finite and misshapen cases; rotation_about and
axis_angle against scipy and each other, on every branch; the frame changes against numpy's
matrix products (to an ulp: the sums run left to right, BLAS's in its own order), and
frame_pose against frame_point and frame_rotation written into a copy, bit for bit."""
import math
import struct

import numpy as np
import pytest

from controller._servo_math import (
    axis_angle,
    clip3,
    finite3,
    frame_point,
    frame_pose,
    frame_rotation,
    frame_vector,
    rotation_about,
    toward3,
)


def _finite3_reference(value):
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        return None
    values = arr.tolist()
    return values if all(map(math.isfinite, values)) else None


@pytest.mark.parametrize("value", [
    np.array([0.1, -0.2, 0.3]), [0.1, -0.2, 0.3], (1, 2, 3), [1, 2.5, 3], np.arange(6.0)[::2], np.float32([0.1, 0.2, 0.3]),
    np.arange(3), np.array([math.nan, 0.0, 0.0]), [0.0, math.inf, 0.0], np.array([0.0, 0.0, -math.inf]), np.zeros(4),
    np.zeros(2), np.zeros((3, 1)), np.zeros((1, 3)), 5.0, [], None, np.eye(4)[:3, 3], np.eye(3)[1],
])
def test_finite3_is_the_numpy_check(value):
    got = finite3(value)
    expected = _finite3_reference(value)
    assert got == expected and (got is None or all(type(v) is float for v in got))


def test_finite3_refuses_what_numpy_refuses():
    with pytest.raises(ValueError):
        finite3([[1.0], [2.0, 3.0]])
    with pytest.raises(ValueError):
        finite3("abc")


def _bits(values):
    return struct.pack("3d", *values)  # the same doubles, signed zeros and NaNs included


def test_clip3_and_toward3_choose_as_min_and_max_do():
    rng = np.random.default_rng(11)
    specials = [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300]
    for _ in range(3000):
        x, lo, hi = (rng.normal(size=3).tolist() for _ in range(3))
        if rng.random() < 0.3:
            x[rng.integers(3)] = specials[rng.integers(len(specials))]
        if rng.random() < 0.2:
            lo[rng.integers(3)] = x[0]  # ties
        expected = [min(max(x[i], lo[i]), hi[i]) for i in range(3)]
        got = clip3(x, lo, hi)
        assert _bits(got) == _bits(expected)
        step = abs(float(rng.normal())) * 0.1 if rng.random() < 0.9 else math.inf
        expected = [min(max(hi[i], x[i] - step), x[i] + step) for i in range(3)]
        got = toward3(x, hi, step)
        assert _bits(got) == _bits(expected)


def test_clip3_and_toward3_need_three_values():
    with pytest.raises(ValueError, match="3-vectors"):
        clip3([0.0, 0.0], [0.0] * 3, [1.0] * 3)
    with pytest.raises(ValueError, match="3-vectors"):
        clip3([0.0] * 4, [0.0] * 3, [1.0] * 3)
    with pytest.raises(ValueError, match="3-vectors"):
        toward3([0.0] * 3, [0.0] * 2, 0.1)
    with pytest.raises(TypeError):
        clip3([0.0] * 3, [0.0] * 3)
    with pytest.raises(TypeError):
        toward3([0.0] * 3, [0.0] * 3, "fast")


def test_rotation_about_is_rodrigues_and_matches_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(2)
    for _ in range(500):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = float(rng.uniform(-4.0, 4.0))
        R = rotation_about(tuple(axis.tolist()), angle)
        assert R.shape == (3, 3) and R.dtype == np.float64
        np.testing.assert_allclose(R, Rotation.from_rotvec(axis * angle).as_matrix(), rtol=0, atol=1e-14)
        x, y, z = axis.tolist()
        c, s = math.cos(angle), math.sin(angle)
        assert R[0, 1] == x * y * (1.0 - c) - z * s and R[2, 2] == c + z * z * (1.0 - c)  # Python's order, exactly
    with pytest.raises(ValueError, match="math domain"):
        rotation_about((1.0, 0.0, 0.0), math.inf)
    with pytest.raises(ValueError, match="3-vector"):
        rotation_about((1.0, 0.0), 0.1)


def test_axis_angle_inverts_rotation_about_on_every_branch():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(4)
    for k in range(2000):
        R = Rotation.random(random_state=k).as_matrix()
        (x, y, z), angle = axis_angle(R)
        assert 0.0 <= angle <= math.pi and abs(math.hypot(x, y, z) - 1.0) < 1e-15
        np.testing.assert_allclose(rotation_about((x, y, z), angle), R, rtol=0, atol=1e-13)
    for diag, axis in (((1.0, -1.0, -1.0), (1.0, 0.0, 0.0)), ((-1.0, 1.0, -1.0), (0.0, 1.0, 0.0)),
                       ((-1.0, -1.0, 1.0), (0.0, 0.0, 1.0))):  # half turns: the three non-trace branches
        got_axis, angle = axis_angle(np.diag(diag))
        assert angle == math.pi and np.allclose(np.abs(got_axis), axis, atol=0)
    assert axis_angle(np.eye(3)) == ((1.0, 0.0, 0.0), 0.0)
    small = rng.normal(size=3) * 1e-9
    (x, y, z), angle = axis_angle(Rotation.from_rotvec(small).as_matrix())
    np.testing.assert_allclose(np.array([x, y, z]) * angle, small, rtol=1e-6)
    with pytest.raises(ValueError, match="3x3"):
        axis_angle(np.zeros((2, 3)))
    assert all(map(math.isnan, (*axis_angle(np.full((3, 3), math.nan))[0], axis_angle(np.full((3, 3), math.nan))[1])))


def test_frame_changes_are_the_matrix_products_to_an_ulp():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(6)
    for k in range(300):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.random(random_state=k).as_matrix(), rng.normal(0, 0.2, 3)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = Rotation.random(random_state=500 + k).as_matrix(), rng.normal(0, 0.1, 3)
        p = pose[:3, 3]  # a strided view, as the assistance hands it over
        got = frame_point(T, p)
        assert all(type(v) is float for v in got)
        np.testing.assert_allclose(got, T[:3, :3] @ p + T[:3, 3], rtol=0, atol=2e-16)
        np.testing.assert_allclose(frame_vector(T, p.tolist()), T[:3, :3] @ p, rtol=0, atol=2e-16)
        R = frame_rotation(T, pose)
        assert R.shape == (3, 3) and R.dtype == np.float64
        np.testing.assert_array_equal(R, frame_rotation(T, pose[:3, :3].copy()))
        np.testing.assert_allclose(R, T[:3, :3] @ pose[:3, :3], rtol=0, atol=5e-16)
    nan = frame_point(T, [math.nan, 0.0, 0.0])  # carried through: the blender's input check refuses it
    assert math.isnan(nan[0]) and finite3(nan) is None
    with pytest.raises(ValueError, match="4x4"):
        frame_point(np.eye(3), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="3-vector"):
        frame_vector(np.eye(4), [0.0, 0.0])
    with pytest.raises(ValueError, match="3x3 rotation or a 4x4"):
        frame_rotation(np.eye(4), np.eye(2))


def test_frame_pose_is_frame_point_and_frame_rotation_written_into_a_copy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    for k in range(200):
        T, pose = np.eye(4), np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.random(random_state=k).as_matrix(), rng.normal(0, 0.2, 3)
        pose[:3, :3], pose[:3, 3] = Rotation.random(random_state=900 + k).as_matrix(), rng.normal(0, 0.1, 3)
        before = pose.copy()
        p, R = rng.normal(0, 0.05, 3).tolist(), Rotation.random(random_state=1900 + k).as_matrix()
        moved = frame_pose(T, pose, p, None)
        assert moved.shape == (4, 4) and moved.dtype == np.float64 and moved is not pose
        assert moved[:3, 3].tolist() == frame_point(T, p)
        np.testing.assert_array_equal(moved[:3, :3], pose[:3, :3])
        turned = frame_pose(T, pose, p, R)
        np.testing.assert_array_equal(turned[:3, :3], frame_rotation(T, R))
        assert turned[:3, 3].tolist() == frame_point(T, p)
        np.testing.assert_array_equal(turned[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_array_equal(pose, before)  # the operator's pose is left as it was
    with pytest.raises(ValueError, match="4x4 pose"):
        frame_pose(np.eye(4), np.eye(3), [0.0, 0.0, 0.0], None)
    with pytest.raises(ValueError, match="3x3 rotation or None"):
        frame_pose(np.eye(4), np.eye(4), [0.0, 0.0, 0.0], np.eye(4))
