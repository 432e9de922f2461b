"""What a lock-step run needs of its scenario file, whatever the task: the tick, the scene,
the links, the controller, the operator's hand, C-IAC and the endoscope.

`ScenarioBase` is the scenario without its task; `harness.scenarios.Scenario` adds the
union of the task schemas (each task package owns its own). The rig and the episode loop
read only these sections, so they never import a task.
"""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from harness.emulators.endoscope import EndoscopeConfig
from harness.emulators.endoscope_faults import EndoscopeFaults
from harness.emulators.latency import LinkImpairment
from harness.operators.skill import OperatorSkill
from harness.scene import Scene
from harness.schema import FileModel


class Links(FileModel):
    """Impairments of each link; the paper's 50 ms sits on the teleoperation (sigma.7) link."""

    sigma7: LinkImpairment = LinkImpairment()
    bus: LinkImpairment = LinkImpairment(delay=0.0)
    display_delay: float = Field(0.033, ge=0.0, description="camera-to-display latency the operator sees, s")


class ControllerSettings(FileModel):
    scale: float = Field(0.3, gt=0.0, description="tool motion per master motion")
    watchdog: float = Field(0.030, gt=0.0, description="s without a master sample before the arm holds")
    heartbeat_timeout: float = Field(0.100, gt=0.0, description="s without a PSM heartbeat before FAULT")


class EndoscopeSettings(FileModel):
    """The endoscope in a run: off by default (the target-reaching study's ramp needs no camera)."""

    enabled: bool = False
    camera: EndoscopeConfig = EndoscopeConfig()
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    faults: EndoscopeFaults = EndoscopeFaults()
    latency: LinkImpairment = LinkImpairment(delay=0.033)


class CiacSettings(FileModel):
    """C-IAC as the scenario runs it (task frame, m); the paper's study values by default."""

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
    positioning_height: float = Field(0.004, gt=0)
    handoff_height: float = Field(0.02, gt=0)
    pull_height: float = Field(0.01, gt=0)
    turn_rate: float = Field(0.5, gt=0, description="fastest autonomous turn of the needle-plane alignment, rad/s")
    intent_backend: Literal["filterpy", "scalar"] = Field(
        "filterpy", description="the intent Kalman filter: filterpy, or its per-axis scalar form (same to 1e-9 m)")

    @model_validator(mode="after")
    def _workspace_not_empty(self) -> CiacSettings:
        if not all(lo < hi for lo, hi in zip(self.workspace_lo, self.workspace_hi)):
            raise ValueError(f"workspace_lo {self.workspace_lo} must lie below workspace_hi {self.workspace_hi} on every axis")
        return self


class TaskSection(FileModel):
    """What every task schema has: the `kind` that tags it in the scenario file."""

    kind: str


class ScenarioBase(FileModel):
    """A scenario's sections that are not the task (`harness.scenarios.Scenario` adds it)."""

    name: str
    description: str = ""
    period: float = Field(0.001, gt=0, description="s of one control tick")
    time_limit: float = Field(180.0, gt=0, description="simulated seconds before the run is cut")
    scene: Scene = Scene()
    links: Links = Links()
    controller: ControllerSettings = ControllerSettings()
    operator: OperatorSkill = OperatorSkill()
    task: TaskSection
    ciac: CiacSettings = CiacSettings()
    endoscope: EndoscopeSettings = EndoscopeSettings()
    record_rate: float = Field(50.0, gt=0, description="Hz at which kinematics are recorded")
