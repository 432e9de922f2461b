"""Clipping the phantom to the view before projecting (harness endoscope)."""
from __future__ import annotations

import numpy as np
import pytest

from harness.emulators.endoscope_draw import clip_polygon


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_a_polygon_inside_the_view_is_unchanged():
    square = np.array([[-0.01, -0.01, 0.2], [0.01, -0.01, 0.2], [0.01, 0.01, 0.2], [-0.01, 0.01, 0.2]])
    np.testing.assert_array_equal(clip_polygon(square, 0.01, 1.0, 1.0), square)


def test_a_plane_receding_behind_the_camera_is_cut_at_the_near_plane_and_the_pyramid():
    # a floor 0.1 m below the camera, from 1 m behind it to 1 m ahead, 2 m wide
    floor = np.array([[-1.0, 0.1, -1.0], [1.0, 0.1, -1.0], [1.0, 0.1, 1.0], [-1.0, 0.1, 1.0]])
    clipped = clip_polygon(floor, 0.05, 0.5, 0.5)
    assert clipped is not None
    assert clipped[:, 2].min() == pytest.approx(0.2)  # |Y| <= 0.5 Z with Y = 0.1 puts the edge at Z = 0.2
    assert np.all(np.abs(clipped[:, 0]) <= 0.5 * clipped[:, 2] + 1e-12)
    # trapezoid from Z = 0.2 (half width 0.1) to Z = 1 (half width 0.5), depth 0.8: area 0.48
    assert _area(clipped[:, [0, 2]]) == pytest.approx(0.48)


def test_a_polygon_wholly_behind_the_camera_is_gone():
    behind = np.array([[-0.1, 0.0, -0.2], [0.1, 0.0, -0.2], [0.0, 0.1, -0.3]])
    assert clip_polygon(behind, 0.01, 1.0, 1.0) is None
