"""Faults of the teleoperation link: the sigma.7's bytes, its pose, its connection, its delay.

The link's latency changes through the server's `set_impairment`; the damage to the
bytes wraps the server's send queue `_tx` (a private attribute) in a `WireTap`.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from controller import kinematics
from firmware_io.sigma7 import Sigma7State
from harness.emulators.latency import LinkImpairment
from harness.faults import wire
from harness.faults.injector_base import Injector
from harness.faults.spec import FaultInjection
from harness.lockstep.rig import Rig

#: kind -> the mutation it puts on the socket, from (at, params)
MUTATIONS: dict[str, Callable[[float, dict], wire.FrameMutation]] = {
    "sigma7_silent": lambda at, p: wire.Silence(at, None, at + p.get("duration", math.inf)),
    "sigma7_bad_magic": lambda at, p: wire.BadMagic(at, p.get("count", 1)),
    "sigma7_bad_length": lambda at, p: wire.BadLength(at, p.get("count", 1)),
    "sigma7_bad_crc": lambda at, p: wire.BadCrc(at, p.get("count", 1)),
    "sigma7_crc_burst": lambda at, p: wire.BadCrc(at, None, at + p["duration"]),
    "sigma7_duplicate": lambda at, p: wire.Duplicate(at, p.get("count", 1)),
    "sigma7_replay": lambda at, p: wire.Replay(at, p.get("count", 1), p.get("age", 0.1)),
    "sigma7_reorder": lambda at, p: wire.Reorder(at, p.get("count", 1)),
    "sigma7_stale_timestamp": lambda at, p: wire.StaleTimestamp(at, p.get("count", 1), p.get("age", 0.2)),
    "sigma7_non_finite": lambda at, p: wire.NonFinite(at, p.get("count", 1)),
    "sigma7_bad_rotation": lambda at, p: wire.BadRotation(at, p.get("count", 1)),
    "sigma7_split": lambda at, p: wire.Split(at, p.get("count", 1), p.get("head", 17)),
    "sigma7_merge": lambda at, p: wire.Merge(at, p.get("count", 1)),
    "sigma7_jitter": lambda at, p: wire.QueueSwing(at, p["swing"], p["period"], at + p.get("duration", math.inf)),
}


class Sigma7WireFault(Injector):
    """A `FrameMutation` on the bytes the arm's master emulator writes to its socket."""

    def __init__(self, spec: FaultInjection, mutation: wire.FrameMutation | None = None) -> None:
        super().__init__(spec)
        self.mutation = mutation if mutation is not None else MUTATIONS[spec.kind](spec.at, spec.params)
        self.tap: wire.WireTap | None = None

    @property
    def onset(self) -> float | None:
        """The first damaged frame on the wire (known during the tick that wrote it)."""
        return self.mutation.first_at

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        server = rig.servers[self.arm]
        if self.tap is None:
            self.tap = server._tx = wire.WireTap(server._tx, self.mutation)
        self.tap.tick(now)


class MasterMotion(Sigma7WireFault):
    """The master reports a pose it was not at (a step: a jump; a ramp: a drift) from `at`.

    params: `jump` (m, master frame), `speed` (m/s, the direction that drives the tool
    at its remote centre of motion), `spin` (rad/s about `axis`, master frame). The
    onset of a ramp is the first tick whose commanded target (teleoperation, blended by
    C-IAC) an independent inverse kinematics call finds unreachable; a jump's onset is
    its first frame.
    """

    def __init__(self, spec: FaultInjection) -> None:
        p = spec.params
        self._jump = np.asarray(p.get("jump", (0.0, 0.0, 0.0)), dtype=float)
        self._speed, self._spin = float(p.get("speed", 0.0)), float(p.get("spin", 0.0))
        self._axis = np.asarray(p.get("axis", (1.0, 0.0, 0.0)), dtype=float)
        self._direction = np.zeros(3)
        rotvec = (lambda t: self._spin * t * self._axis) if self._spin else None
        super().__init__(spec, wire.Rewrite(spec.at, self._offset, rotvec))
        self._ramp = not self._jump.any()
        self._unreachable_at: float | None = None

    @property
    def onset(self) -> float | None:
        return self._unreachable_at if self._ramp else self.mutation.first_at

    def _offset(self, elapsed: float) -> np.ndarray:
        return self._jump + self._speed * elapsed * self._direction

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if self._speed and now >= self.at and not self._direction.any():
            link = rig.controller.links[self.arm]
            tip = kinematics.forward(link.psm.measured_js().position)[:3, 3]
            self._direction = link.mapping.R_psm_master.T @ (-tip / np.linalg.norm(tip))
        super().before_tick(now, rig, hands)

    def after_tick(self, now: float, rig: Rig) -> float | None:
        link = rig.controller.links[self.arm]
        if (self._ramp and self._unreachable_at is None and self.mutation.first_at is not None
                and link.command is not None):
            target = commanded_target(rig, self.arm)
            if target is not None:
                try:
                    kinematics.inverse(target, q_seed=link.command.q)
                except kinematics.KinematicsError:
                    self._unreachable_at = now
        return None


def commanded_target(rig: Rig, arm: int) -> np.ndarray | None:
    """The tool pose the controller was asked for this tick, rebuilt from what it exposes:
    the teleoperation target of the newest master sample, with C-IAC's blended position
    (its record's `target`, task frame) in place of the operator's when C-IAC runs."""
    link, latest = rig.controller.links[arm], rig.clients[arm].latest
    if not link.mapping.engaged or latest is None:
        return None
    target = link.mapping.target(latest.position, latest.rotation)
    assist = rig.controller.assistance.get(arm)
    blended = assist.record().get("target") if assist is not None else None
    if blended is not None:
        T_psm_task = assist.T_psm_task
        target[:3, 3] = T_psm_task[:3, :3] @ np.asarray(blended) + T_psm_task[:3, 3]
    return target


class Sigma7Disconnect(Injector):
    """The master drops its TCP connection at `at` (params: reset, for a TCP reset)."""

    def start(self, now: float, rig: Rig) -> None:
        rig.servers[self.arm].disconnect(reset=bool(self.spec.params.get("reset", False)))
        self._onset = now


class LinkLatency(Injector):
    """The teleoperation link's delay and jitter change at `at` (params: delay, jitter, s)."""

    def start(self, now: float, rig: Rig) -> None:
        server = rig.servers[self.arm]
        server.set_impairment(LinkImpairment(**{**server.impairment.model_dump(), **self.spec.params}))
        self._onset = now
