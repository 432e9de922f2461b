"""The devices a bench file can name: each `backend` and the class that opens it, imported on use.

Modelled on python-can's interface table (`can.interfaces.BACKENDS`, interface name ->
module and bus class): `BACKENDS` maps the `backend` a bench file writes for a device to
"module:Class", and the module is imported only when a bench opens such a device, so
reading or checking a bench file loads no device code. A new kind of device is one class
and one entry here, not a branch in `controller.assembly.build_controller`.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import can

from firmware_io.clock import Clock

if TYPE_CHECKING:  # the configs are the bench schema's
    from controller.bench import PsmCanConfig, Sigma7TcpMaster

#: backend name -> "module:Class" of its opener (a `Backend`), imported on first use
BACKENDS: dict[str, str] = {
    "sigma7-tcp": "controller.device_backends:Sigma7Tcp",
    "psm-can": "controller.device_backends:PsmCan",
}


class DeviceOpenError(RuntimeError):
    """A device of the bench could not be opened; the message names the device and its address."""


@dataclass
class Opening:
    """What every opener needs: the injected clock, the stack that closes what it opened, the bus shim."""

    clock: Clock
    opened: ExitStack
    wrap_bus: Callable[[int, can.BusABC], can.BusABC] | None


class Backend(Protocol):
    """Opens one device of a bench for arm `arm`; what it opened is closed by `ctx.opened`."""

    @staticmethod
    def open(config: Any, arm: int, ctx: Opening) -> Any: ...


def backend(name: str) -> Backend:
    """The opener class of backend `name`, its module imported now (KeyError: not in BACKENDS)."""
    module, _, attribute = BACKENDS[name].partition(":")
    return getattr(importlib.import_module(module), attribute)


def open_device(config: Sigma7TcpMaster | PsmCanConfig, name: str, arm: int, ctx: Opening) -> Any:
    """The opened device of `config` (its backend's opener); DeviceOpenError names `name` and the address."""
    opener = backend(config.backend)
    try:
        return opener.open(config, arm, ctx)
    except (OSError, ValueError, can.CanError) as error:
        raise DeviceOpenError(f"{name} ({config.describe()}): {type(error).__name__}: {error}") from error
