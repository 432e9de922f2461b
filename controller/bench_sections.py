"""The bench file's sections for the paper's whole system: endoscope, task, C-IAC, recogniser.

`camera`, `task`, `ciac` and `recognition` are optional sections of a bench file
(`controller.bench.BenchConfig`), validated as strictly as the devices: unknown keys,
NaN and inf are errors, every number has its physical range, every 4x4 pose must be a
rigid transform, and `camera.calibration_file` is read with `cv2.FileStorage` at load.
The rules across sections (`check_sections`): `ciac` needs `task` and PSM1; the Beta
confidence needs `camera`; `recognition` needs both pairs of arms (its features are both
masters and both tools). `ciac` with neither `recognition` nor a surgeme source given by
the caller is refused when the system is built (`controller.system.build_system`).
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import cv2
import numpy as np
from pydantic import BaseModel, Field, PrivateAttr, ValidationError, field_validator, model_validator

from controller.bench_fields import STRICT, Pose, field_error, rigid_pose
from controller.calibration_file import read_calibration
from controller.ciac import CiacConfig
from firmware_io.endoscope import CameraModel

if TYPE_CHECKING:
    from controller.bench import BenchConfig

__all__ = ["API", "CameraSection", "CiacSection", "Intrinsics", "RecognitionSection", "T_camera_psm1",
           "TaskSection", "check_sections", "ciac_config"]

#: `camera.api` -> the cv2.VideoCapture backend it names
API: dict[str, int] = {"any": cv2.CAP_ANY, "ffmpeg": cv2.CAP_FFMPEG, "gstreamer": cv2.CAP_GSTREAMER,
                       "v4l2": cv2.CAP_V4L2}
#: a task-frame coordinate on the suture pad, m
TaskMetres = Annotated[float, Field(ge=-1.0, le=1.0)]
Point3 = tuple[TaskMetres, TaskMetres, TaskMetres]


class Intrinsics(BaseModel):
    """Pinhole intrinsics, px."""

    model_config = STRICT

    fx: float = Field(..., gt=0.0, le=1e5)
    fy: float = Field(..., gt=0.0, le=1e5)
    cx: float = Field(..., ge=0.0, le=1e5)
    cy: float = Field(..., ge=0.0, le=1e5)


class CameraSection(BaseModel):
    """The endoscope: what cv2.VideoCapture opens, its calibration, and PSM1 in its frame."""

    model_config = STRICT

    source: str | int = Field(..., description="URL, GStreamer pipeline, video file, or a device index")
    api: Literal["any", "ffmpeg", "gstreamer", "v4l2"] = "any"
    rate_hz: float = Field(30.0, gt=0.0, le=1000.0, description="expected frame rate, Hz")
    width: int = Field(640, ge=16, le=8192)
    height: int = Field(480, ge=16, le=8192)
    intrinsics: Intrinsics | None = None
    distortion: tuple[float, float, float, float, float] | None = Field(
        None, description="k1 k2 p1 p2 k3 (absent: none); only with intrinsics")
    calibration_file: str | None = Field(None, min_length=1,
                                         description="OpenCV FileStorage: camera_matrix, dist_coeffs")
    T_camera_psm1: Pose = Field(..., description="PSM1's base in the camera, from registration")
    # the calibration as plain tuples, so that two equal sections compare equal
    _K: tuple[tuple[float, ...], ...] = PrivateAttr()
    _dist: tuple[float, ...] = PrivateAttr()

    @field_validator("source", mode="before")
    @classmethod
    def _source(cls, value: object) -> str | int:
        if isinstance(value, bool) or not isinstance(value, (str, int)):
            raise ValueError(f"a URL, GStreamer pipeline, video file or device index, got {value!r}")
        if isinstance(value, str) and not value.strip():
            raise ValueError("an empty source: give a URL, GStreamer pipeline, video file or device index")
        if isinstance(value, int) and not 0 <= value <= 255:
            raise ValueError(f"device index {value}: a V4L2 index is 0 to 255")
        return value

    @field_validator("distortion")
    @classmethod
    def _distortion(cls, value: tuple | None) -> tuple | None:
        if value is not None and not all(abs(v) <= 100.0 for v in value):
            raise ValueError(f"distortion coefficients lie within +-100, got {list(value)}")
        return value

    @field_validator("T_camera_psm1")
    @classmethod
    def _pose(cls, value: Pose) -> Pose:
        return rigid_pose(value, "T_camera_psm1")

    @model_validator(mode="after")
    def _calibration(self) -> CameraSection:
        if (self.intrinsics is None) == (self.calibration_file is None):
            raise ValueError("give exactly one of intrinsics (with distortion) or calibration_file")
        if self.calibration_file is not None:
            if self.distortion is not None:
                raise ValueError("distortion comes from calibration_file: give one or the other")
            try:
                K, dist, _ = read_calibration(self.calibration_file)
            except ValueError as error:
                raise field_error("calibration_file", str(error)) from None
        else:
            i = self.intrinsics
            if not (i.cx <= self.width and i.cy <= self.height):
                raise field_error("intrinsics", f"the principal point ({i.cx}, {i.cy}) lies outside the "
                                        f"{self.width}x{self.height} image")
            K = np.array([[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]])
            dist = np.array(self.distortion if self.distortion is not None else [0.0] * 5, dtype=float)
        self._K, self._dist = tuple(map(tuple, K.tolist())), tuple(dist.tolist())
        return self

    def camera_model(self) -> CameraModel:
        """The calibration as the tracker uses it."""
        return CameraModel(width=self.width, height=self.height, K=np.array(self._K), dist=np.array(self._dist))


class TaskSection(BaseModel):
    """The suture pad (ChArUco task frame) in the camera, its entry points and the paradigms' heights."""

    model_config = STRICT

    T_camera_task: Pose = Field(..., description="the board in the camera at setup")
    entry_points: tuple[Point3, ...] = Field(..., min_length=1, max_length=8, description="task frame, m")
    positioning_height: float = Field(0.004, gt=0.0, le=0.2, description="m above the pad")
    handoff_height: float = Field(0.02, gt=0.0, le=0.2, description="m above the pad")
    pull_height: float = Field(0.01, gt=0.0, le=0.2, description="m above the pad")
    throws: int = Field(4, ge=1, le=8, description="throws of the suture, at most one per entry point")

    @field_validator("T_camera_task")
    @classmethod
    def _pose(cls, value: Pose) -> Pose:
        return rigid_pose(value, "T_camera_task")

    @model_validator(mode="after")
    def _enough_points(self) -> TaskSection:
        if self.throws > len(self.entry_points):
            raise field_error("throws", f"{self.throws} throws need as many entry points, "
                                f"entry_points has {len(self.entry_points)}")
        return self


class CiacSection(BaseModel):
    """C-IAC on PSM1: the fields of harness CiacSettings, and CiacConfig's re-index and frame timeout."""

    model_config = STRICT

    confidence: Literal["beta", "ramp"] = "beta"
    ramp_duration: float = Field(2.0, gt=0.0, le=600.0, description="s for the ramp to reach lam_max")
    lam_max: float = Field(0.8, gt=0.0, le=1.0)
    beta_window: int = Field(30, ge=1, le=10000, description="frames in the Beta confidence's window")
    beta_w1: float = Field(1.0, gt=0.0, le=1e6)
    beta_w0: float = Field(1.0, gt=0.0, le=1e6)
    L1: float = Field(100.0, gt=0.0, le=1e5, description="operator stiffness, N/m")
    L2: float = Field(2.0, ge=0.0, le=1e4, description="operator viscosity, N s/m")
    lead: float = Field(0.05, ge=0.0, le=1.0, description="prediction horizon (the link delay), s")
    turn_rate: float = Field(0.5, gt=0.0, le=10.0, description="fastest autonomous turn, rad/s")
    intent_backend: Literal["filterpy", "scalar"] = "filterpy"
    workspace_lo: Point3 = (-0.03, -0.06, -0.01)
    workspace_hi: Point3 = (0.12, 0.06, 0.06)
    reindex_on_handback: bool = True
    frame_timeout: float | None = Field(None, gt=0.0, le=10.0,
                                        description="s without a frame before autonomy stops (beta only; default 0.1)")

    @model_validator(mode="after")
    def _consistent(self) -> CiacSection:
        if not all(lo < hi for lo, hi in zip(self.workspace_lo, self.workspace_hi)):
            raise field_error("workspace_hi", f"workspace_lo {list(self.workspace_lo)} must lie below workspace_hi "
                                      f"{list(self.workspace_hi)} on every axis")
        if self.frame_timeout is not None and self.confidence != "beta":
            raise field_error("frame_timeout", "only with confidence: beta (the ramp does not watch the camera)")
        return self

    @property
    def timeout(self) -> float | None:
        """CiacConfig.frame_timeout: the given one or 0.1 s with the Beta confidence, None with the ramp."""
        if self.confidence != "beta":
            return None
        return self.frame_timeout if self.frame_timeout is not None else 0.1


class RecognitionSection(BaseModel):
    """The online surgeme Transformer and the paper's EMA + threshold after it."""

    model_config = STRICT

    model: str = Field(..., min_length=1, description="model file (.srm), relative to the working directory")
    ema_window: int = Field(10, ge=1, le=1000, description="EMA span in steps")
    threshold: float = Field(0.8, ge=0.0, le=1.0, description="EMA a class must reach to be emitted")
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="sampling rate; must be the model's")

    @field_validator("model")
    @classmethod
    def _exists(cls, value: str) -> str:
        if not Path(value).is_file():
            raise ValueError(f"{value!r}: no such model file")
        return value


def T_camera_psm1(bench: BenchConfig) -> np.ndarray:
    """PSM1's base in the camera: `camera.T_camera_psm1`, else `psms.psm1.T_camera_psm`."""
    if bench.camera is not None:
        return np.array(bench.camera.T_camera_psm1, dtype=float)
    return np.array(bench.psms["psm1"].T_camera_psm, dtype=float)


def ciac_config(bench: BenchConfig, dt: float = 0.001) -> CiacConfig:
    """The CiacConfig of `bench` (ciac and task sections) for a controller ticking every `dt` s."""
    ciac, task, camera = bench.ciac, bench.task, bench.camera
    rate = {} if camera is None else {"frame_period": 1.0 / camera.rate_hz}
    return CiacConfig(
        entry_points=tuple(tuple(float(v) for v in p) for p in task.entry_points),
        workspace_lo=ciac.workspace_lo, workspace_hi=ciac.workspace_hi,
        positioning_height=task.positioning_height, handoff_height=task.handoff_height,
        pull_height=task.pull_height, dt=dt, L1=ciac.L1, L2=ciac.L2, lead=ciac.lead, turn_rate=ciac.turn_rate,
        intent_backend=ciac.intent_backend, reindex_on_handback=ciac.reindex_on_handback,
        frame_timeout=ciac.timeout, **rate)


def check_sections(bench: BenchConfig) -> None:
    """The rules across sections (ValueError naming the section); called by BenchConfig's validator."""
    if bench.recognition is not None and len(bench.masters) != 2:
        raise field_error("recognition", "the recogniser reads both masters and both tools: give both pairs of arms")
    psm1 = bench.psms.get("psm1")
    if bench.camera is not None and psm1 is not None and psm1.T_camera_psm is not None:
        if not np.allclose(psm1.T_camera_psm, bench.camera.T_camera_psm1, rtol=0.0, atol=1e-9):
            raise field_error("camera", "T_camera_psm1 and psms.psm1.T_camera_psm differ: one registration, one pose")
    if bench.ciac is None:
        return
    if psm1 is None:
        raise field_error("ciac", "C-IAC assists PSM1: give masters.right and psms.psm1")
    if bench.task is None:
        raise field_error("ciac", "C-IAC needs the task section (entry points, heights)")
    if bench.ciac.confidence == "beta" and bench.camera is None:
        raise field_error("ciac", "the Beta confidence needs the camera section (or confidence: ramp)")
    if bench.camera is None and psm1.T_camera_psm is None:
        raise field_error("ciac", "C-IAC needs PSM1's pose in the camera: camera.T_camera_psm1 or psms.psm1.T_camera_psm")
    try:
        ciac_config(bench)
    except ValidationError as error:
        problem = "; ".join(e["msg"].removeprefix("Value error, ") for e in error.errors(include_url=False))
        raise field_error("ciac", f"the task's points and heights against the workspace: {problem}") from None
