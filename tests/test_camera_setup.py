"""The lab's endoscope setup through `ciac-harness camera`: a calibration from rendered
ChArUco views recovers the emulated camera's intrinsics, a registration from rendered
PSM1 poses and their joints recovers T_camera_psm1, one image gives the pad's
T_camera_task, and bad files are one line, exit 2."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.camera_setup import camera_from_file
from firmware_io.endoscope import CameraModel
from harness.cli import main
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ScenePoses
from harness.scene import Scene

SCENE, CAMERA = Scene(), CameraModel()


def _board_views(folder: Path, n: int = 14) -> None:
    """`n` images of the board alone, tilted up to 35 degrees, 0.15 to 0.22 m away (both tools 3 m under the table)."""
    endoscope = EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=3))
    away = np.eye(4)
    away[:3, 3] = [0.0, 0.0, -3.0]
    rng = np.random.default_rng(0)
    for k in range(n):
        T_camera_task = np.eye(4)
        T_camera_task[:3, :3] = Rotation.from_euler(
            "xyz", [180 + rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-30, 30)], degrees=True).as_matrix()
        T_camera_task[:3, 3] = [rng.uniform(-0.04, 0.0), rng.uniform(-0.04, 0.0), rng.uniform(0.15, 0.22)]
        poses = ScenePoses(SCENE.T_world_camera @ T_camera_task, away, away, away[:3, 3] - [0, 0, 0.1], away[:3, 3] - [0, 0, 0.1])
        cv2.imwrite(str(folder / f"board-{k:02d}.png"), endoscope.render(float(k), poses).frame.image)


def _pose_views(folder: Path, n: int = 24) -> Path:
    """PSM1 at `n` poses with the keydot towards the camera: images and a poses file."""
    endoscope = EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=2))
    rng, entries = np.random.default_rng(5), []
    for k in range(n):
        q = view_joints(rng, SCENE, max_tilt_deg=45.0)
        image = endoscope.capture(float(k), ScenePoses.from_joints(SCENE, q, park_joints(SCENE))).frame.image
        cv2.imwrite(str(folder / f"pose-{k:02d}.png"), image)
        entries.append({"image": f"pose-{k:02d}.png", "joints": q.tolist()})
    path = folder / "poses.json"
    path.write_text(json.dumps({"poses": entries}))
    return path


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("board")
    _board_views(folder)
    out = folder / "calibration.yaml"
    assert main(["camera", "calibrate", str(folder), "--out", str(out)]) == 0
    return out


def test_calibration_recovers_the_emulated_intrinsics(calibrated: Path) -> None:
    model = camera_from_file(calibrated)
    assert (model.width, model.height) == (640, 480)
    assert model.K[0, 0] == pytest.approx(800.0, rel=0.01) and model.K[1, 1] == pytest.approx(800.0, rel=0.01)
    assert abs(model.K[0, 2] - 320.0) < 8.0 and abs(model.K[1, 2] - 240.0) < 8.0
    assert model.dist[0] == pytest.approx(-0.08, abs=0.02)  # the emulated barrel distortion's k1


def test_registration_recovers_T_camera_psm1(calibrated: Path, tmp_path: Path) -> None:
    import yaml

    poses = _pose_views(tmp_path)
    out = tmp_path / "registration.yaml"
    assert main(["camera", "register", "--poses", str(poses), "--calibration", str(calibrated), "--out", str(out)]) == 0
    written = yaml.safe_load(out.read_text())
    T = np.array(written["T_camera_psm1"])
    truth = np.linalg.inv(SCENE.T_world_camera) @ SCENE.T_world_psm(1)
    assert np.linalg.norm(T[:3, 3] - truth[:3, 3]) < 0.002  # m, with intrinsics from the calibration
    assert np.degrees(Rotation.from_matrix(truth[:3, :3].T @ T[:3, :3]).magnitude()) < 1.0
    assert written["residual_rms_mm"] < 2.0 and written["views"] == 24


def test_board_pose_is_the_pads_pose_in_the_camera(calibrated: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    import yaml

    endoscope = EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=4))
    frame = endoscope.capture(0.0, ScenePoses.from_joints(SCENE, park_joints(SCENE), park_joints(SCENE))).frame
    cv2.imwrite(str(tmp_path / "pad.png"), frame.image)
    capsys.readouterr()
    assert main(["camera", "board", str(tmp_path / "pad.png"), "--calibration", str(calibrated)]) == 0
    T = np.array(yaml.safe_load(capsys.readouterr().out)["T_camera_task"])
    truth = np.linalg.inv(SCENE.T_world_camera) @ SCENE.T_world_task
    assert np.linalg.norm(T[:3, 3] - truth[:3, 3]) < 0.002
    assert np.degrees(Rotation.from_matrix(truth[:3, :3].T @ T[:3, :3]).magnitude()) < 1.0


def _one_line_error(capsys: pytest.CaptureFixture, argv: list[str], *expected: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(text in err for text in expected), err


def test_bad_setup_input_is_one_line_and_writes_nothing(tmp_path: Path, calibrated: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "never.yaml"
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    _one_line_error(capsys, ["camera", "calibrate", str(blank), "--out", str(out)], "a calibration needs 5")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    _one_line_error(capsys, ["camera", "calibrate", str(tmp_path / "junk.png"), "--out", str(out)], "junk.png", "not an image")
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps({"poses": [{"image": "blank.png", "joints": [0.0] * 5}]}))
    _one_line_error(capsys, ["camera", "register", "--poses", str(poses), "--calibration", str(calibrated), "--out", str(out)],
                    "poses.0.joints", "6 finite numbers")
    poses.write_text(json.dumps({"poses": [{"image": "blank.png", "joints": [0.0] * 6}]}))
    _one_line_error(capsys, ["camera", "register", "--poses", str(poses), "--calibration", str(calibrated), "--out", str(out)],
                    "keydot was seen in 0 of 1")
    _one_line_error(capsys, ["camera", "register", "--poses", str(poses), "--calibration", str(tmp_path / "none.yaml"),
                             "--out", str(out)], "none.yaml", "no such calibration file")
    _one_line_error(capsys, ["camera", "board", str(blank), "--calibration", str(calibrated)], "blank.png",
                    "board is not seen")
    assert not out.exists()
