"""Bench files: which devices, real or emulated, the production controller talks to.

A bench file (YAML) names each master's backend and address, each PSM's python-can bus
and how the camera sees that PSM, and the teleoperation settings. This module is the
schema only: `load_bench` validates a file into a `BenchConfig`, `dump_bench` writes one.
`controller.assembly.build_controller` opens its devices through the registry
(`controller.device_registry`, keyed by each device's `backend`), so the lock-step rig,
a dry run against `ciac-harness emulate` and the lab build the same `Controller` in the
same way: only the file differs.

Pairing is the dVRK's: the right master drives PSM1, the left master PSM2. A bench may
hold one pair or both. Links without authentication stay on loopback: a sigma.7 master
elsewhere needs a key (docs/security.md), and no python-can bus may reach a network peer
off loopback (`controller.can_options` says, for every interface python-can knows, which
option names one: socketcand's `host`, the serial URL `socket://host:port` of slcan and
its kin); udp_multicast is refused outright. Every number is checked at load (finite, in
range), and a bad file is one `BenchError` line: `file: field.path: what is wrong`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from controller.bench_fields import STRICT, Pose, Rotation3, check_rotation, field_error, rigid_pose
from controller.bench_sections import CameraSection, CiacSection, RecognitionSection, TaskSection, check_sections
from controller.can_options import interface_problem, option_problem
from controller.teleop import SCALE_RANGE
from firmware_io.net import is_loopback

__all__ = ["PAIRS", "BenchConfig", "BenchError", "CanBusConfig", "PsmCanConfig", "Sigma7TcpMaster", "TeleopSettings",
           "dump_bench", "load_bench"]

#: arm -> (master side, PSM name): the right hand drives PSM1, the left PSM2
PAIRS: dict[int, tuple[str, str]] = {1: ("right", "psm1"), 2: ("left", "psm2")}
Port = Annotated[int, Field(ge=1, le=65535)]


class BenchError(ValueError):
    """A bench file that does not validate; the message names the file and the field."""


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


class CanBusConfig(BaseModel):
    """The keyword arguments of `can.Bus(**kwargs)`: interface, channel and whatever else it takes."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    interface: str
    channel: Any

    @field_validator("interface")
    @classmethod
    def _known_interface(cls, value: str) -> str:
        problem = interface_problem(value)
        if problem is not None:
            raise ValueError(problem)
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
        problem = option_problem(self.interface, self.kwargs())
        if problem is not None:
            option, message = problem
            raise ValueError(message) if option is None else field_error(option, message)
        return self

    def kwargs(self) -> dict[str, Any]:
        return self.model_dump()

    def describe(self) -> str:
        kwargs = self.kwargs()
        where = f" {kwargs['host']}:{kwargs['port']}" if "host" in kwargs and "port" in kwargs else ""
        return f"{self.interface}{where} channel {self.channel}"


class PsmCanConfig(BaseModel):
    """A PSM on a python-can bus speaking firmware_io/psm.dbc, and its pose as the camera sees it."""

    model_config = STRICT

    backend: Literal["psm-can"]
    bus: CanBusConfig
    R_camera_psm: Rotation3 | None = Field(None, description="rotation of the PSM base in the camera")
    T_camera_psm: Pose | None = Field(None, description="full pose, e.g. from registration")

    @field_validator("R_camera_psm")
    @classmethod
    def _is_rotation(cls, value: tuple | None) -> tuple | None:
        if value is not None:
            check_rotation(np.array(value), "R_camera_psm")
        return value

    @field_validator("T_camera_psm")
    @classmethod
    def _is_pose(cls, value: tuple | None) -> tuple | None:
        if value is not None:
            rigid_pose(value, "T_camera_psm")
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
