"""Fault scenario files: a base scenario, one fault, the reaction expected and its bound.

A fault file (harness/scenarios/faults/*.yaml) composes with a bundled scenario: the
base runs as it always does (operator, links, C-IAC, endoscope), cut to `duration`
simulated seconds, and the fault is injected at `fault.at` through the real parts (the
bytes of the sigma.7 socket, the PSM emulator's knobs, frames on the joint bus, the
endoscope's feed, the link's impairment, the loop's period). `expect` names the
reactions that count as detection (any one of them) and the bound on the latency from
the fault's onset to the first of them.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from harness.cli_defaults import FAULT_DIR
from harness.exit_status import BadInput
from harness.scenarios import Scenario, load_scenario
from harness.schema import FileModel, load_yaml_model


class Reaction(FileModel):
    """One observable reaction; exactly one field is set.

    - `state`: the arm's supervisor enters this state (HOLD, FAULT, ...);
    - `event`: the controller emits an event of this kind (ik_failed, ...);
    - `reject`: the sigma.7 client's decoder counts a rejection for this reason;
    - `intact`: the frames the fault touched are all decoded, none lost or refused;
    - `lambda_at_most`: C-IAC's lambda on the arm is at or below this value.
    """

    model_config = ConfigDict(frozen=True)

    state: str | None = None
    event: str | None = None
    reject: str | None = None
    intact: bool | None = None
    lambda_at_most: float | None = Field(None, ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _one(self) -> Reaction:
        set_fields = [k for k, v in self.model_dump().items() if v is not None]
        if len(set_fields) != 1:
            raise ValueError(f"a reaction names exactly one of state, event, reject, intact, lambda_at_most; got {set_fields}")
        return self

    def describe(self) -> str:
        key, value = next((k, v) for k, v in self.model_dump().items() if v is not None)
        return f"{key} {value}"


class Expectation(FileModel):
    model_config = ConfigDict(frozen=True)

    any_of: list[Reaction] = Field(..., min_length=1)
    bound: float = Field(..., gt=0.0, description="s from the fault's onset to the first reaction")
    why: str = Field("", description="where the bound comes from")


def _non_finite(value: Any, where: str = "") -> str | None:
    """The dotted path of the first NaN or infinity in nested dicts and lists, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else where
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _non_finite(item, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None


class FaultInjection(FileModel):
    model_config = ConfigDict(frozen=True)

    kind: str
    at: float = Field(..., ge=0.0, description="simulated s at which the injection starts")
    arm: Literal[1, 2] = 1
    params: dict[str, Any] = Field({}, description="the injector's own knobs; every number in them finite")

    @field_validator("params")
    @classmethod
    def _finite(cls, params: dict[str, Any]) -> dict[str, Any]:
        where = _non_finite(params)
        if where is not None:
            raise ValueError(f"{where}: Input should be a finite number")
        return params


class FaultScenario(FileModel):
    model_config = ConfigDict(frozen=True)

    name: str
    description: str = ""
    base: str = Field(..., description="the bundled scenario it composes with, e.g. target-reaching")
    controller: Literal["traditional", "ciac"] = "traditional"
    duration: float = Field(..., gt=0.0, le=10.0, description="simulated s the run lasts")
    fault: FaultInjection
    expect: Expectation

    @model_validator(mode="after")
    def _inside(self) -> FaultScenario:
        if not self.fault.at < self.duration:
            raise ValueError(f"fault at {self.fault.at} s does not happen within the run's {self.duration} s")
        return self

    def base_scenario(self) -> Scenario:
        """The base scenario cut to this run's duration."""
        return load_scenario(self.base).model_copy(update={"time_limit": self.duration})


def load_fault(path: Path) -> FaultScenario:
    """One fault file, checked whole before anything runs: its schema, its base scenario and
    its injector (kind and parameters); `BadInput` naming the file and the field otherwise."""
    from harness.faults.kinds import build_injector  # the injectors import this module

    fault = load_yaml_model(path, FaultScenario, "a fault scenario")
    try:
        base = fault.base_scenario()
    except BadInput as error:
        raise BadInput(f"{path}: base: {error}") from None
    try:
        build_injector(fault.fault).prepare(base)
    except (ValueError, TypeError) as error:  # an unknown kind, a missing or mistyped parameter
        raise BadInput(f"{path}: fault: {error}") from None
    return fault


def load_faults(directory: Path = FAULT_DIR, names: list[str] | None = None) -> list[FaultScenario]:
    """Every fault file in `directory` (sorted by file name), or only those `names`;
    `BadInput` for a bad file, an unknown name or a folder without any."""
    faults = [load_fault(p) for p in sorted(directory.glob("*.yaml"))]
    if not faults:
        raise BadInput(f"{directory}: no fault scenario files (*.yaml) in it")
    if names:
        known = {f.name for f in faults}
        missing = sorted(set(names) - known)
        if missing:
            raise BadInput(f"--only: no fault scenario named {', '.join(missing)}; known: {', '.join(sorted(known))}")
        faults = [f for f in faults if f.name in names]
    return faults
