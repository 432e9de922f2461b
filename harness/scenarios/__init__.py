"""Scenario files (YAML) and their schema; `load_scenario` takes a name or a path."""
from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field

from harness.emulators.endoscope import EndoscopeConfig
from harness.emulators.endoscope_faults import EndoscopeFaults
from harness.emulators.latency import LinkImpairment
from harness.operators.reaching import OperatorSkill
from harness.scene import Scene
from harness.suture.task import SutureTask

SCENARIO_DIR = Path(__file__).parent


class Links(BaseModel):
    """Impairments of each link; the paper's 50 ms sits on the teleoperation (sigma.7) link."""

    model_config = ConfigDict(extra="forbid")

    sigma7: LinkImpairment = LinkImpairment()
    bus: LinkImpairment = LinkImpairment(delay=0.0)
    display_delay: float = Field(0.033, ge=0.0, description="camera-to-display latency the operator sees, s")


class ReachingTask(BaseModel):
    """The paper's first study: entry points on a line at given distances from a start pose."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["target_reaching"] = "target_reaching"
    start: tuple[float, float, float] = Field(..., description="tool-tip start, task frame, m")
    direction: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    distances: list[float] = Field(..., description="entry points from the start, along `direction`, m")
    surface_z: float = 0.0
    insert_depth: float = 0.003
    tolerance: float = 0.002
    return_to_start: bool = True


class ControllerSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scale: float = 0.3
    watchdog: float = 0.030
    heartbeat_timeout: float = 0.100


class EndoscopeSettings(BaseModel):
    """The endoscope in a run: off by default (the target-reaching study's ramp needs no camera)."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    camera: EndoscopeConfig = EndoscopeConfig()
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    faults: EndoscopeFaults = EndoscopeFaults()
    latency: LinkImpairment = LinkImpairment(delay=0.033)


class CiacSettings(BaseModel):
    """C-IAC as the scenario runs it (task frame, m); the paper's study values by default."""

    model_config = ConfigDict(extra="forbid")

    confidence: Literal["ramp", "beta"] = Field("ramp", description="ramp: the target-reaching study's linear lambda")
    ramp_duration: float = Field(2.0, gt=0, description="s for lambda to rise from 0 to lam_max")
    lam_max: float = Field(0.8, gt=0, le=1)
    beta_window: int = Field(30, gt=0, description="frames in the Beta confidence's window")
    beta_w1: float = Field(1.0, gt=0)
    beta_w0: float = Field(1.0, gt=0)
    L1: float = Field(100.0, gt=0, description="operator stiffness of the IAC model, N/m")
    L2: float = Field(2.0, ge=0, description="operator viscosity of the IAC model, N s/m")
    lead: float = Field(0.05, ge=0, description="prediction horizon of the target estimate, s (the link delay)")
    workspace_lo: tuple[float, float, float] = (-0.03, -0.06, -0.01)
    workspace_hi: tuple[float, float, float] = (0.12, 0.06, 0.06)
    positioning_height: float = 0.004
    handoff_height: float = 0.02
    pull_height: float = 0.01
    turn_rate: float = Field(0.5, gt=0, description="fastest autonomous turn of the needle-plane alignment, rad/s")
    intent_backend: Literal["filterpy", "scalar"] = Field(
        "filterpy", description="the intent Kalman filter: filterpy, or its per-axis scalar form (same to 1e-9 m)")


class Scenario(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    description: str = ""
    period: float = 0.001
    time_limit: float = Field(180.0, gt=0, description="simulated seconds before the run is cut")
    scene: Scene = Scene()
    links: Links = Links()
    controller: ControllerSettings = ControllerSettings()
    operator: OperatorSkill = OperatorSkill()
    task: ReachingTask | SutureTask = Field(..., discriminator="kind")
    ciac: CiacSettings = CiacSettings()
    endoscope: EndoscopeSettings = EndoscopeSettings()
    record_rate: float = Field(50.0, gt=0, description="Hz at which kinematics are recorded")


def scenario_path(name: str) -> Path:
    """The file of a bundled scenario (`target-reaching`) or an explicit path."""
    candidate = Path(name)
    if candidate.suffix in (".yaml", ".yml") and candidate.exists():
        return candidate
    bundled = SCENARIO_DIR / f"{name.replace('-', '_')}.yaml"
    if not bundled.exists():
        known = sorted(p.stem.replace("_", "-") for p in SCENARIO_DIR.glob("*.yaml"))
        raise FileNotFoundError(f"no scenario {name!r}: bundled ones are {known}, or give a .yaml path")
    return bundled


def load_scenario(name: str) -> Scenario:
    path = scenario_path(name)
    with path.open() as f:
        data = yaml.safe_load(f)
    try:
        return Scenario.model_validate(data)
    except Exception as error:  # pydantic's message names the field; add the file
        raise ValueError(f"{path}: {error}") from error
