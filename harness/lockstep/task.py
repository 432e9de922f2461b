"""What the episode loop asks of a task (`Task`) and of what acts around each tick (`TickHook`).

A task owns its operator model, its metrics and its result; the loop owns the clock, the
display delay line, the endoscope, the hooks, the rig and the recording of the commands
and events (`harness.lockstep.episode.run_episode`). Target reaching
(`harness.reaching.runner`) and the suture (`harness.suture.runner`) implement `Task`.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, TypeVar

import numpy as np

from firmware_io.sigma7 import Sigma7State
from harness.emulators.endoscope import Occluder, SceneOccluder
from harness.lockstep.rig import Rig, TickProfile
from harness.lockstep.scenario_bench import TaskBench
from harness.recording import Recorder

if TYPE_CHECKING:
    from harness.foxglove_channels import RunChannels

#: what the display shows the operator (a tip position, a suture `View`)
V = TypeVar("V")
#: a task's result (`RunResult`, `SutureResult`)
R = TypeVar("R", covariant=True)


class TickHook(Protocol):
    """Something that acts around every lock-step tick: fault injection and wire taps
    (harness.faults). `before_tick` sees the hands about to be published."""

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None: ...

    def after_tick(self, now: float, rig: Rig) -> None: ...


@dataclass
class Episode:
    """What the loop measured of a finished episode, for the task's result."""

    ticks: int
    sim_time_s: float
    wall_time_s: float  # the loop's own wall time, reported only
    events: list[dict]  # `harness.lockstep.events.run_events`
    command_digest: str  # "" without a recording
    commands: int
    recording: str | None
    profile: TickProfile | None


class Task(Protocol[V, R]):
    """One task run on the rig, one tick at a time (see the module docstring)."""

    @property
    def done(self) -> bool:
        """The operator has finished the task (the loop then stops)."""

    def start_joints(self) -> dict[int, np.ndarray]:
        """Per arm, the joints the emulated PSMs start at."""

    def bench(self) -> TaskBench:
        """What the rig's controller is built with besides the scenario's devices: C-IAC on
        the task's numbers or not, a recogniser, C-IAC's surgeme source."""

    def reset(self, rig: Rig) -> Sequence[Occluder | SceneOccluder]:
        """Build whatever needs the rig (the operator's hands aligned with the tools, the
        needle); returns what the endoscope draws into every frame besides the scene."""

    def describe(self) -> str:
        """The run as the `run_start` event tells it."""

    def hands(self, now: float, seen: V | None) -> dict[int, Sigma7State]:
        """Per arm, the hand on the master at `now`, from what the display shows (None at first)."""

    def after_tick(self, now: float, tick: int, rig: Rig) -> V | None:
        """The task's bookkeeping after `rig.tick` (metrics); returns what goes on the
        display now (it reaches the operator a display delay later), or None."""

    def record(self, now: float, tick: int, recorder: Recorder, channels: RunChannels) -> None:
        """Record the task's topics; called at the scenario's record rate."""

    def result(self, episode: Episode) -> R:
        """The run's result, once the loop has ended and the rig is closed."""
