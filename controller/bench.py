"""Bench files: which devices, real or emulated, the production controller talks to.

A bench file (YAML) names each master's backend and address, each PSM's python-can bus
and how the camera sees that PSM, and the teleoperation settings. `build_controller`
opens every device through one registry (`controller.device_registry.BACKENDS`, keyed by
each device's `backend`),
so the lock-step rig, a dry run against `ciac-harness emulate` and the lab build the
same `Controller` in the same way: only the file differs.

Pairing is the dVRK's: the right master drives PSM1, the left master PSM2. A bench may
hold one pair or both. Links without authentication stay on loopback: a sigma.7 master
elsewhere needs a key (docs/security.md), and no python-can bus may reach a network peer
off loopback (`controller.device_registry.NETWORK_OPTIONS` says, for every interface
python-can knows, which option names one: socketcand's `host`, the serial URL
`socket://host:port` of slcan and its kin); udp_multicast is refused outright. Every number is checked at load (finite, in
range), and a bad file is one `BenchError` line: `file: field.path: what is wrong`.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated, Any, Literal

import can
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from controller.bench_sections import CameraSection, CiacSection, RecognitionSection, TaskSection, check_sections
from controller.controller import ArmLink, Controller
from controller.device_registry import (  # DeviceOpenError is raised through build_controller: re-exported
    FORBIDDEN_INTERFACES,
    DeviceOpenError,
    Opening,
    network_peers,
    open_device,
)
from controller.safety import ArmSupervisor
from controller.teleop import SCALE_RANGE, TeleopMapping
from firmware_io.clock import Clock
from firmware_io.net import is_loopback

__all__ = ["PAIRS", "BenchConfig", "BenchError", "CanBusConfig", "DeviceOpenError", "PsmCanConfig",
           "Sigma7TcpMaster", "TeleopSettings", "build_controller", "dump_bench", "load_bench"]

#: arm -> (master side, PSM name): the right hand drives PSM1, the left PSM2
PAIRS: dict[int, tuple[str, str]] = {1: ("right", "psm1"), 2: ("left", "psm2")}
#: what an interface needs beyond `interface` and `channel` (None: any value)
INTERFACE_NEEDS: dict[str, dict[str, Any]] = {
    "socketcand": {"host": None, "port": None},
    "socketcan": {"fd": True},  # the joint bus is CAN FD: 32-byte SETPOINT, 64-byte STATE
}
ROTATION_TOL = 1e-6
#: |translation| of T_camera_psm, m: the endoscope and a PSM base share one operating table
MAX_CAMERA_DISTANCE = 5.0

#: every model of the schema: unknown keys and NaN / inf are errors wherever they appear
STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
#: an entry of a rotation matrix, with the slack that computed rotations carry (-1.0000000000000002)
Unit = Annotated[float, Field(ge=-1.0 - ROTATION_TOL, le=1.0 + ROTATION_TOL)]
Metres = Annotated[float, Field(ge=-MAX_CAMERA_DISTANCE, le=MAX_CAMERA_DISTANCE)]
Row3 = tuple[Unit, Unit, Unit]
Row4 = tuple[Unit, Unit, Unit, Metres]
Port = Annotated[int, Field(ge=1, le=65535)]


class BenchError(ValueError):
    """A bench file that does not validate; the message names the file and the field."""


def _field_error(field: str, message: str) -> ValidationError:
    """An error at `field` of the model being validated (pydantic prefixes the model's own path)."""
    return ValidationError.from_exception_data("bench", [InitErrorDetails(
        type=PydanticCustomError("bench_field", message), loc=(field,), input=None)])


class Sigma7TcpMaster(BaseModel):
    """A sigma.7 (emulator, or the lab's SDK bridge) streaming over TCP (docs/protocols.md)."""

    model_config = STRICT

    backend: Literal["sigma7-tcp"]
    host: str = Field(..., min_length=1)
    port: Port
    watchdog: float = Field(0.030, gt=0.0, le=1.0, description="s without a state before the arm holds")
    connect_timeout: float = Field(2.0, gt=0.0, le=60.0, description="s to open the TCP connection")
    key_file: str | None = Field(None, description="pre-shared key file (chmod 600); relative to the working directory")
    key_env: str | None = Field(None, description="name of an environment variable holding the key")

    @model_validator(mode="after")
    def _authenticated_off_loopback(self) -> Sigma7TcpMaster:
        if self.key_file is not None and self.key_env is not None:
            raise ValueError("give key_file or key_env, not both")
        if not is_loopback(self.host) and self.key_file is None and self.key_env is None:
            raise ValueError(f"host {self.host!r} is not loopback: an unauthenticated master stream stays on "
                             "loopback, so give key_file or key_env (docs/security.md)")
        return self

    def describe(self) -> str:
        return f"{self.backend} {self.host}:{self.port}"


def _number_problem(value: Any) -> str | None:
    """Why a number among python-can's options is refused (NaN, inf, negative), or None.

    python-can's numeric options (bitrates, queue sizes, timeouts, filter ids) are all >= 0.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not math.isfinite(value):
        return f"{value} is not a finite number"
    return f"{value} is negative; python-can's numeric options are >= 0" if value < 0 else None


def _numbers(value: Any, path: str) -> list[tuple[str, Any]]:
    """(dotted path, number) for every number in a python-can option (lists and mappings walked)."""
    if isinstance(value, dict):
        return [n for key, item in value.items() for n in _numbers(item, f"{path}.{key}")]
    if isinstance(value, (list, tuple)):
        return [n for i, item in enumerate(value) for n in _numbers(item, f"{path}.{i}")]
    return [(path, value)]


class CanBusConfig(BaseModel):
    """The keyword arguments of `can.Bus(**kwargs)`: interface, channel and whatever else it takes."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    interface: str
    channel: Any

    @field_validator("interface")
    @classmethod
    def _known_interface(cls, value: str) -> str:
        if value in FORBIDDEN_INTERFACES:
            raise ValueError(f"python-can interface {value!r} is not allowed: {FORBIDDEN_INTERFACES[value]}")
        if value not in can.VALID_INTERFACES:
            raise ValueError(f"unknown python-can interface {value!r}; known: {', '.join(sorted(can.VALID_INTERFACES))}")
        return value

    @field_validator("channel")
    @classmethod
    def _channel(cls, value: Any) -> str | int:
        if isinstance(value, bool) or not isinstance(value, (str, int)) or value == "":
            raise ValueError(f"a python-can channel is a name or a number, got {value!r}")
        if isinstance(value, int) and value < 0:
            raise ValueError(f"channel {value} is negative")
        return value

    @model_validator(mode="after")
    def _options(self) -> CanBusConfig:
        """What the interface needs is there, every number is finite and >= 0, every peer is local."""
        kwargs = self.kwargs()
        for key, wanted in INTERFACE_NEEDS.get(self.interface, {}).items():
            if key not in kwargs or (wanted is not None and kwargs[key] != wanted):
                shown = f"{key}: {str(wanted).lower()}" if wanted is not None else key
                raise ValueError(f"interface {self.interface} needs {shown}")
        for key, value in kwargs.items():
            for path, number in _numbers(value, key):
                problem = _number_problem(number)
                if problem is not None:
                    raise _field_error(path, problem)
        port = kwargs.get("port")
        if port is not None and (isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535):
            raise _field_error("port", f"{port!r} is not a TCP/UDP port (an integer 1 to 65535)")
        for option, host in network_peers(self.interface, kwargs):
            if not is_loopback(host):
                raise _field_error(option, f"{kwargs[option]} is not loopback: a python-can bus stays on "
                                           "this machine (127.0.0.0/8, ::1, localhost) since its link has no "
                                           "authentication; run the daemon or serial bridge locally, or tunnel it")
        return self

    def kwargs(self) -> dict[str, Any]:
        return self.model_dump()

    def describe(self) -> str:
        kwargs = self.kwargs()
        where = f" {kwargs['host']}:{kwargs['port']}" if "host" in kwargs and "port" in kwargs else ""
        return f"{self.interface}{where} channel {self.channel}"


def _rotation(R: np.ndarray, name: str) -> None:
    error = float(np.abs(R @ R.T - np.eye(3)).max())
    if error > ROTATION_TOL or np.linalg.det(R) < 0.0:
        raise ValueError(f"{name} must be a rotation (orthonormal, det +1 within {ROTATION_TOL}); "
                         f"|R R^T - I| = {error:.2e}, det = {np.linalg.det(R):+.6f}")


class PsmCanConfig(BaseModel):
    """A PSM on a python-can bus speaking firmware_io/psm.dbc, and its pose as the camera sees it."""

    model_config = STRICT

    backend: Literal["psm-can"]
    bus: CanBusConfig
    R_camera_psm: tuple[Row3, Row3, Row3] | None = Field(None, description="rotation of the PSM base in the camera")
    T_camera_psm: tuple[Row4, Row4, Row4, Row4] | None = Field(None, description="full pose, e.g. from registration")

    @field_validator("R_camera_psm")
    @classmethod
    def _is_rotation(cls, value: tuple | None) -> tuple | None:
        if value is not None:
            _rotation(np.array(value), "R_camera_psm")
        return value

    @field_validator("T_camera_psm")
    @classmethod
    def _is_pose(cls, value: tuple | None) -> tuple | None:
        if value is not None:
            T = np.array(value)
            if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
                raise ValueError(f"T_camera_psm must end with the row [0, 0, 0, 1], got {T[3].tolist()}")
            _rotation(T[:3, :3], "the rotation of T_camera_psm")
        return value

    @model_validator(mode="after")
    def _one_of_the_two(self) -> PsmCanConfig:
        if (self.R_camera_psm is None) == (self.T_camera_psm is None):
            raise ValueError("give exactly one of R_camera_psm or T_camera_psm")
        return self

    @property
    def rotation(self) -> np.ndarray:
        """R_camera_psm (3x3) from whichever of the two was given."""
        if self.R_camera_psm is not None:
            return np.array(self.R_camera_psm, dtype=float)
        return np.array(self.T_camera_psm, dtype=float)[:3, :3]

    def describe(self) -> str:
        return f"{self.backend} {self.bus.describe()}"


class TeleopSettings(BaseModel):
    model_config = STRICT

    scale: float = Field(0.3, ge=SCALE_RANGE[0], le=SCALE_RANGE[1], description="tool motion per master motion")
    heartbeat_timeout: float = Field(0.100, gt=0.0, le=10.0, description="s without a PSM heartbeat before FAULT")


class BenchConfig(BaseModel):
    """One bench: masters by side, PSMs by name, and the teleoperation settings."""

    model_config = STRICT

    name: str = "bench"
    description: str = ""
    masters: dict[Literal["right", "left"], Sigma7TcpMaster]
    psms: dict[Literal["psm1", "psm2"], PsmCanConfig]
    teleop: TeleopSettings = TeleopSettings()
    camera: CameraSection | None = None
    task: TaskSection | None = None
    ciac: CiacSection | None = None
    recognition: RecognitionSection | None = None

    @model_validator(mode="after")
    def _complete_pairs(self) -> BenchConfig:
        for side, psm in PAIRS.values():
            if (side in self.masters) != (psm in self.psms):
                raise ValueError(f"masters.{side} drives psms.{psm}: give both or neither")
        if not self.masters:
            raise ValueError("a bench needs at least one master and its PSM")
        check_sections(self)
        return self

    def arms(self) -> list[tuple[int, Sigma7TcpMaster, PsmCanConfig]]:
        return [(arm, self.masters[side], self.psms[psm]) for arm, (side, psm) in PAIRS.items() if side in self.masters]


def _one_line(error: ValidationError) -> str:
    """pydantic's multi-line report as `field.path: message`, one per error, joined by "; "."""
    parts = []
    for item in error.errors(include_url=False):
        where = ".".join(str(part) for part in item["loc"])
        message = item["msg"].removeprefix("Value error, ")
        parts.append(f"{where}: {message}" if where else message)
    return " ".join("; ".join(parts).split())


def _read_yaml(path: Path) -> Any:
    """The YAML document in `path`; BenchError (one line, naming the file) if there is none."""
    try:
        text = path.read_bytes()
    except IsADirectoryError:
        raise BenchError(f"{path}: is a directory, not a bench file (YAML)") from None
    except OSError as error:
        raise BenchError(f"{path}: cannot read the bench file: {error.strerror or error}") from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise BenchError(f"{path}: not valid YAML{where}: {error.problem or error.context}") from None
    except yaml.reader.ReaderError as error:  # a binary file: the reader refuses its bytes
        raise BenchError(f"{path}: not a YAML text file: byte {error.position}: {error.reason}") from None
    except yaml.YAMLError as error:
        raise BenchError(f"{path}: not valid YAML: {' '.join(str(error).split())}") from None


def load_bench(path: str | Path) -> BenchConfig:
    """Read and validate a bench file. BenchError, one line naming the file and the field, for a
    file that cannot be read, is not YAML, is not a mapping, or does not validate."""
    path = Path(path)
    data = _read_yaml(path)
    if not isinstance(data, dict):
        kinds = {str: "a string", int: "a number", float: "a number", bool: "a boolean", list: "a list"}
        got = "an empty file" if data is None else kinds.get(type(data), f"a YAML {type(data).__name__}")
        raise BenchError(f"{path}: a bench file is a YAML mapping (name, masters, psms, teleop), got {got}")
    try:
        return BenchConfig.model_validate(data)
    except ValidationError as error:
        raise BenchError(f"{path}: {_one_line(error)}") from error


def dump_bench(bench: BenchConfig, header: str = "") -> str:
    """The YAML of `bench` (what `load_bench` reads back equal), after an optional comment header."""
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + yaml.safe_dump(bench.model_dump(mode="json", exclude_none=True), sort_keys=False,
                                    default_flow_style=None)


def build_controller(
    bench: BenchConfig,
    clock: Clock,
    resources: ExitStack | None = None,
    wrap_bus: Callable[[int, can.BusABC], can.BusABC] | None = None,
) -> Controller:
    """Open every device of `bench` on `clock` and return the controller that drives them.

    The opened links are closed again if any device fails to open; on success they
    belong to `resources` (closed when it closes) or, without it, to the process.
    `wrap_bus(arm, bus)` may put a harness shim (latency, loss) around a PSM's bus.
    """
    with ExitStack() as opened:
        ctx = Opening(clock, opened, wrap_bus)
        links = []
        for arm, master_config, psm_config in bench.arms():
            side, psm_name = PAIRS[arm]
            master = open_device(master_config, f"{side} master", arm, ctx)
            psm = open_device(psm_config, psm_name, arm, ctx)
            R_psm_camera = psm_config.rotation.T
            links.append(ArmLink(
                arm=arm, master=master, psm=psm,
                mapping=TeleopMapping(R_psm_camera, bench.teleop.scale),
                supervisor=ArmSupervisor(arm, master_config.watchdog, bench.teleop.heartbeat_timeout),
            ))
        controller = Controller(links)
        owned = opened.pop_all()
    if resources is not None:
        resources.enter_context(owned)
    return controller

