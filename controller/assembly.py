"""Assembly: the production controller built from a validated bench, every device opened through the registry.

Kept apart from the schema (controller.bench) so that reading or checking a bench file
needs neither the controller nor any device code.
"""
from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack

import can

from controller.arm_link import ArmLink
from controller.bench import PAIRS, BenchConfig
from controller.controller import Controller
from controller.device_registry import Opening, open_device
from controller.safety import ArmSupervisor
from controller.teleop import TeleopMapping
from controller.workers import INLINE, Processing
from firmware_io.clock import Clock


def build_controller(
    bench: BenchConfig,
    clock: Clock,
    resources: ExitStack | None = None,
    wrap_bus: Callable[[int, can.BusABC], can.BusABC] | None = None,
    vision: Processing = INLINE,
    recognition: Processing = INLINE,
) -> Controller:
    """Open every device of `bench` on `clock` and return the controller that drives them.

    The opened links are closed again if any device fails to open; on success they
    belong to `resources` (closed when it closes) or, without it, to the process.
    `wrap_bus(arm, bus)` may put a harness shim (latency, loss) around a PSM's bus; `vision` and
    `recognition` say how the controller's workers deliver (controller.workers).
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
        controller = Controller(links, vision=vision, recognition=recognition)
        owned = opened.pop_all()
    if resources is not None:
        resources.enter_context(owned)
    return controller

