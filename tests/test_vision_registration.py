"""Camera-to-PSM1 registration: a known transform comes back, from synthetic and from
rendered keydot poses, and degenerate input is refused."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.registration import RegistrationError, keydot_in_psm1, register
from controller.vision import MarkerTracker
from firmware_io.endoscope import CameraModel
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ScenePoses
from harness.scene import Scene


def _known() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [170.0, -40.0, 12.0], degrees=True).as_matrix()
    T[:3, 3] = [0.02, -0.05, 0.18]
    return T


def _pairs(n: int, rng: np.random.Generator, noise_m: float, noise_rad: float) -> tuple[list, list]:
    X = _known()
    psm, cam = [], []
    for _ in range(n):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        T[:3, 3] = rng.uniform([-0.05, -0.05, -0.15], [0.05, 0.05, -0.08])
        M = X @ T
        M[:3, 3] += rng.normal(0.0, noise_m, 3)
        M[:3, :3] = M[:3, :3] @ Rotation.from_rotvec(rng.normal(0.0, noise_rad, 3)).as_matrix()
        psm.append(T)
        cam.append(M)
    return cam, psm


def _offset(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude())


def test_recovers_a_known_transform_and_reports_the_noise() -> None:
    cam, psm = _pairs(30, np.random.default_rng(0), 0.0002, 0.005)
    reg = register(cam, psm)
    dp, dr = _offset(_known(), reg.T_camera_psm)
    assert dp < 0.0002 and dr < 0.002
    assert 0.0002 < reg.position_rms < 0.0005  # sqrt(3) x 0.2 mm per pair
    assert np.degrees(reg.rotation_rms) == pytest.approx(np.degrees(0.005 * np.sqrt(3)), rel=0.3)


def test_flipped_orientations_do_not_pull_the_result() -> None:
    rng = np.random.default_rng(1)
    cam, psm = _pairs(30, rng, 0.0002, 0.005)
    for k in (3, 11, 20):  # the planar-pose ambiguity: the tilt of the marker mirrored
        cam[k][:3, :3] = cam[k][:3, :3] @ Rotation.from_rotvec([0.6, 0.0, 0.0]).as_matrix()
    dp, dr = _offset(_known(), register(cam, psm).T_camera_psm)
    assert dp < 0.0003 and dr < 0.003


def test_refuses_too_few_collinear_or_non_finite_pairs() -> None:
    cam, psm = _pairs(2, np.random.default_rng(2), 0.0, 0.0)
    with pytest.raises(RegistrationError, match="at least 3"):
        register(cam, psm)
    cam, psm = _pairs(5, np.random.default_rng(3), 0.0, 0.0)
    for k, T in enumerate(psm):
        T[:3, 3] = [0.01 * k, 0.0, -0.1]
        cam[k] = _known() @ T
    with pytest.raises(RegistrationError, match="collinear"):
        register(cam, psm)
    cam, psm = _pairs(4, np.random.default_rng(4), 0.0, 0.0)
    cam[0][0, 3] = np.nan
    with pytest.raises(RegistrationError, match="non-finite"):
        register(cam, psm)


def test_registration_from_rendered_keydot_poses() -> None:
    scene, camera = Scene(), CameraModel()
    endoscope = EmulatedEndoscope(camera, scene.T_world_camera, EndoscopeConfig(seed=2))
    tracker, rng = MarkerTracker(camera), np.random.default_rng(5)
    cam, psm = [], []
    for k in range(40):
        q = view_joints(rng, scene, max_tilt_deg=45.0)
        rendered = endoscope.capture(float(k), ScenePoses.from_joints(scene, q, park_joints(scene)))
        result = tracker.process(rendered.frame, now=float(k))
        if rendered.truth.keydot_hidden == 0.0 and result.keydot_seen:
            cam.append(result.T_camera_keydot)
            psm.append(keydot_in_psm1(q))
        if len(cam) == 20:
            break
    assert len(cam) == 20
    reg = register(cam, psm)
    truth = np.linalg.inv(scene.T_world_camera) @ scene.T_world_psm(1)
    dp, dr = _offset(truth, reg.T_camera_psm)
    assert dp < 0.001 and np.degrees(dr) < 0.5
    assert np.median(reg.position_residuals) < 0.0006
