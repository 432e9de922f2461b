"""The bench file's camera, task, ciac and recognition sections: every wrong value is one line
naming the bench file and the field, the calibration file is read at load, and the rules
across sections hold."""
from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from controller.bench import BenchError, dump_bench, load_bench
from harness.scenarios import load_scenario

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "harness" / "models" / "suture-expert.srm"


def _poses() -> tuple[list, list]:
    """T_camera_psm1 and T_camera_task of the target-reaching scene (rigid, as registration gives)."""
    scene = load_scenario("target-reaching-camera").scene
    T_camera_world = np.linalg.inv(scene.T_world_camera)
    return (T_camera_world @ scene.T_world_psm(1)).tolist(), (T_camera_world @ scene.T_world_task).tolist()


def system_bench() -> dict:
    """The bundled emulated bench with all four sections, valid."""
    data = yaml.safe_load((ROOT / "harness" / "benches" / "emulated.yaml").read_text())
    T_camera_psm1, T_camera_task = _poses()
    data["camera"] = {"source": "http://127.0.0.1:8090/endoscope.mjpg", "api": "any", "rate_hz": 30.0,
                      "width": 640, "height": 480, "intrinsics": {"fx": 800.0, "fy": 800.0, "cx": 320.0, "cy": 240.0},
                      "distortion": [-0.08, 0.02, 0.0, 0.0, 0.0], "T_camera_psm1": T_camera_psm1}
    data["task"] = {"T_camera_task": T_camera_task, "entry_points": [[0.045, 0.0, 0.0], [0.03, 0.0, 0.0],
                                                                     [0.015, 0.0, 0.0], [0.0, 0.0, 0.0]],
                    "positioning_height": 0.004, "handoff_height": 0.02, "pull_height": 0.01, "throws": 4}
    data["ciac"] = {"confidence": "beta", "lam_max": 0.8, "beta_window": 30, "L1": 100.0, "L2": 2.0,
                    "lead": 0.05, "frame_timeout": 0.1, "reindex_on_handback": True}
    data["recognition"] = {"model": str(MODEL), "ema_window": 10, "threshold": 0.8, "rate_hz": 20.0}
    return data


def _write(data: dict, path: Path) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def _error(data: dict, tmp_path: Path) -> str:
    path = _write(data, tmp_path / "bench.yaml")
    with pytest.raises(BenchError) as caught:
        load_bench(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path}: "), message
    return message


def _set(section: str, **values):
    return lambda d: d[section].update(values)


def _pop(section: str):
    return lambda d: d.pop(section)


def _rotated(T: list, angle: float) -> list:
    """T with its rotation scaled off orthonormal (a non-rigid 'pose')."""
    bad = np.array(T)
    bad[:3, :3] *= 1.0 + angle
    return bad.tolist()


BAD = [
    # camera
    (_set("camera", source=""), "camera.source", "an empty source"),
    (_set("camera", source=-1), "camera.source", "device index -1: a V4L2 index is 0 to 255"),
    (_set("camera", source=[0]), "camera.source", "a URL, GStreamer pipeline, video file or device index, got [0]"),
    (_set("camera", api="dshow"), "camera.api", "'any', 'ffmpeg', 'gstreamer' or 'v4l2'"),
    (_set("camera", rate_hz=0.0), "camera.rate_hz", "greater than 0"),
    (_set("camera", rate_hz=math.nan), "camera.rate_hz", "finite number"),
    (_set("camera", width=0), "camera.width", "greater than or equal to 16"),
    (_set("camera", height=1e6), "camera.height", "less than or equal to 8192"),
    (_set("camera", colour=True), "camera.colour", "Extra inputs"),
    (lambda d: d["camera"]["intrinsics"].update(fx=-800.0), "camera.intrinsics.fx", "greater than 0"),
    (lambda d: d["camera"]["intrinsics"].update(fy=2e5), "camera.intrinsics.fy", "less than or equal to 100000"),
    (lambda d: d["camera"]["intrinsics"].update(cy=math.inf), "camera.intrinsics.cy", "finite number"),
    (lambda d: d["camera"]["intrinsics"].update(cx=700.0), "camera.intrinsics", "outside the 640x480 image"),
    (lambda d: d["camera"]["intrinsics"].update(skew=0.0), "camera.intrinsics.skew", "Extra inputs"),
    (_set("camera", distortion=[0.0, 0.0, 0.0]), "camera.distortion.3", "Field required"),
    (_set("camera", distortion=[1e3, 0.0, 0.0, 0.0, 0.0]), "camera.distortion", "within +-100"),
    (lambda d: d["camera"].pop("intrinsics"), "camera", "exactly one of intrinsics"),
    (_set("camera", calibration_file="cal.yaml"), "camera", "exactly one of intrinsics"),
    (lambda d: (d["camera"].pop("intrinsics"), d["camera"].pop("distortion"),
                d["camera"].update(calibration_file="/nonexistent/cal.yaml")),
     "camera.calibration_file", "'/nonexistent/cal.yaml': no such calibration file"),
    (lambda d: d["camera"].pop("T_camera_psm1"), "camera.T_camera_psm1", "Field required"),
    (lambda d: d["camera"].update(T_camera_psm1=_rotated(d["camera"]["T_camera_psm1"], -0.01)),
     "camera.T_camera_psm1", "orthonormal with det +1"),
    (lambda d: d["camera"]["T_camera_psm1"].__setitem__(3, [0.0, 0.0, 0.1, 1.0]), "camera.T_camera_psm1",
     "must end with the row [0, 0, 0, 1]"),
    (lambda d: d["camera"]["T_camera_psm1"][0].__setitem__(3, 12.0), "camera.T_camera_psm1.0.3",
     "less than or equal to 5"),
    (lambda d: d["camera"]["T_camera_psm1"][1].__setitem__(2, math.nan), "camera.T_camera_psm1.1.2", "finite"),
    # task
    (lambda d: d["task"]["T_camera_task"].pop(), "task.T_camera_task.3", "Field required"),
    (lambda d: d["task"].update(T_camera_task=_rotated(d["task"]["T_camera_task"], -0.2)), "task.T_camera_task",
     "orthonormal"),
    (_set("task", entry_points=[]), "task.entry_points", "at least 1 item"),
    (_set("task", entry_points=[[0.01, 0.0, 0.0]] * 9), "task.entry_points", "at most 8 items"),
    (lambda d: d["task"]["entry_points"][2].__setitem__(0, math.nan), "task.entry_points.2.0", "finite"),
    (lambda d: d["task"]["entry_points"][1].__setitem__(1, 3.0), "task.entry_points.1.1", "less than or equal to 1"),
    (_set("task", positioning_height=0.0), "task.positioning_height", "greater than 0"),
    (_set("task", handoff_height=-0.02), "task.handoff_height", "greater than 0"),
    (_set("task", pull_height=1.0), "task.pull_height", "less than or equal to 0.2"),
    (_set("task", throws=5), "task.throws", "5 throws need as many entry points, entry_points has 4"),
    (_set("task", throws=0), "task.throws", "greater than or equal to 1"),
    (_set("task", wound="x"), "task.wound", "Extra inputs"),
    # ciac
    (_set("ciac", confidence="gamma"), "ciac.confidence", "'beta' or 'ramp'"),
    (_set("ciac", ramp_duration=0.0), "ciac.ramp_duration", "greater than 0"),
    (_set("ciac", lam_max=1.2), "ciac.lam_max", "less than or equal to 1"),
    (_set("ciac", beta_window=0), "ciac.beta_window", "greater than or equal to 1"),
    (_set("ciac", beta_w1=0.0), "ciac.beta_w1", "greater than 0"),
    (_set("ciac", beta_w0=math.inf), "ciac.beta_w0", "finite"),
    (_set("ciac", L1=0.0), "ciac.L1", "greater than 0"),
    (_set("ciac", L2=-1.0), "ciac.L2", "greater than or equal to 0"),
    (_set("ciac", lead=2.0), "ciac.lead", "less than or equal to 1"),
    (_set("ciac", turn_rate=0.0), "ciac.turn_rate", "greater than 0"),
    (_set("ciac", intent_backend="numpy"), "ciac.intent_backend", "'filterpy' or 'scalar'"),
    (_set("ciac", workspace_lo=[0.2, -0.06, -0.01]), "ciac.workspace_hi", "must lie below workspace_hi"),
    (_set("ciac", workspace_lo=[-0.03, math.nan, -0.01]), "ciac.workspace_lo.1", "finite"),
    (_set("ciac", workspace_hi=[0.12, 0.06]), "ciac.workspace_hi.2", "Field required"),
    (_set("ciac", reindex_on_handback="maybe"), "ciac.reindex_on_handback", "valid boolean"),
    (_set("ciac", frame_timeout=0.0), "ciac.frame_timeout", "greater than 0"),
    (_set("ciac", confidence="ramp"), "ciac.frame_timeout", "only with confidence: beta"),
    (_set("ciac", lambda_max=0.8), "ciac.lambda_max", "Extra inputs"),
    # recognition
    (_set("recognition", model="/nonexistent/model.srm"), "recognition.model", "no such model file"),
    (_set("recognition", ema_window=0), "recognition.ema_window", "greater than or equal to 1"),
    (_set("recognition", threshold=1.5), "recognition.threshold", "less than or equal to 1"),
    (_set("recognition", rate_hz=-20.0), "recognition.rate_hz", "greater than 0"),
    (_set("recognition", post="grammar"), "recognition.post", "Extra inputs"),
    # across sections
    (_pop("task"), "ciac", "needs the task section"),
    (_pop("camera"), "ciac", "Beta confidence needs the camera section"),
    (lambda d: (d.pop("camera"), d["ciac"].update(confidence="ramp"), d["ciac"].pop("frame_timeout")), "ciac",
     "camera.T_camera_psm1 or psms.psm1.T_camera_psm"),
    (lambda d: (d["masters"].pop("right"), d["psms"].pop("psm1"), d.pop("recognition")), "ciac",
     "give masters.right and psms.psm1"),
    (lambda d: (d["masters"].pop("left"), d["psms"].pop("psm2")), "recognition", "give both pairs of arms"),
    (lambda d: d["task"]["entry_points"].append([0.5, 0.0, 0.0]), "ciac", "entry point 5"),
    (_set("task", handoff_height=0.1), "ciac", "handoff_height 0.1 lies outside the workspace's z range"),
    (lambda d: (d["psms"]["psm1"].pop("R_camera_psm"),
                d["psms"]["psm1"].update(T_camera_psm=np.eye(4).tolist())), "camera",
     "T_camera_psm1 and psms.psm1.T_camera_psm differ"),
]


@pytest.mark.parametrize("edit, field, words", BAD, ids=[f"{f}:{w[:24]}" for _, f, w in BAD])
def test_every_wrong_value_names_the_file_and_the_field(edit, field, words, tmp_path):
    data = copy.deepcopy(system_bench())
    edit(data)
    message = _error(data, tmp_path)
    assert f": {field}: " in message and words in message, message


def test_the_valid_system_bench_loads_with_its_numbers(tmp_path):
    bench = load_bench(_write(system_bench(), tmp_path / "bench.yaml"))
    model = bench.camera.camera_model()
    np.testing.assert_array_equal(model.K, [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(model.dist, [-0.08, 0.02, 0.0, 0.0, 0.0])
    assert (bench.task.throws, bench.ciac.timeout, bench.recognition.ema_window) == (4, 0.1, 10)
    again = tmp_path / "again.yaml"
    again.write_text(dump_bench(bench))
    assert load_bench(again) == bench  # the four sections round-trip through dump_bench
    ramp = system_bench()
    ramp["ciac"].update(confidence="ramp")
    ramp["ciac"].pop("frame_timeout")
    assert load_bench(_write(ramp, tmp_path / "ramp.yaml")).ciac.timeout is None


def _calibration(path: Path, K: np.ndarray, dist: np.ndarray) -> Path:
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("camera_matrix", K)
    storage.write("dist_coeffs", dist)
    storage.release()
    return path


def test_the_calibration_file_is_read_with_filestorage_at_load(tmp_path):
    K = np.array([[812.5, 0.0, 318.25], [0.0, 809.0, 242.5], [0.0, 0.0, 1.0]])
    dist = np.array([[-0.11, 0.03, 0.001, -0.002, 0.0]])
    data = system_bench()
    for key in ("intrinsics", "distortion"):
        data["camera"].pop(key)
    data["camera"]["calibration_file"] = str(_calibration(tmp_path / "endoscope.yaml", K, dist))
    model = load_bench(_write(data, tmp_path / "bench.yaml")).camera.camera_model()
    np.testing.assert_array_equal(model.K, K)
    np.testing.assert_array_equal(model.dist, dist.ravel())


@pytest.mark.parametrize("content, words", [
    ("not: [an, opencv, file", "not an OpenCV FileStorage file"),
    ("%YAML:1.0\n---\ndist_coeffs: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [0., 0., 0., 0., 0.]\n",
     "needs camera_matrix, a 3x3 matrix"),
])
def test_a_bad_calibration_file_names_the_file_and_the_field(content, words, tmp_path):
    calibration = tmp_path / "endoscope.yaml"
    calibration.write_text(content)
    data = system_bench()
    for key in ("intrinsics", "distortion"):
        data["camera"].pop(key)
    data["camera"]["calibration_file"] = str(calibration)
    message = _error(data, tmp_path)
    assert f": camera.calibration_file: '{calibration}': " in message and words in message, message


def test_the_controller_command_refuses_a_bad_section_with_exit_status_2(tmp_path):
    data = system_bench()
    data["ciac"]["lam_max"] = 1.5
    path = _write(data, tmp_path / "bad.yaml")
    out = tmp_path / "out.json"
    done = subprocess.run([sys.executable, "-m", "harness.cli", "controller", "--bench", str(path),
                           "--json", str(out)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"error: {path}: ciac.lam_max: Input should be less than or equal to 1"], done.stderr
    assert not out.exists()
