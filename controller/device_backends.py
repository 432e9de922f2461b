"""The openers `controller.device_registry.BACKENDS` names: a sigma.7 over TCP, a PSM on a python-can bus.

Each turns one validated device of a bench file into the connected client the controller
holds, and registers its closing on the opening's stack. The quirks of python-can's
socketcand client (a connection retried for 10 s, a warning per partial TCP read) are
handled here, where its bus is opened; the project's own socketcand client
(`ciac-socketcand`) gets the same fail-fast check of the daemon's address.
"""
from __future__ import annotations

import logging
import socket
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import can

from controller import kinematics
from firmware_io.psm_bus import PsmClient
from firmware_io.sigma7 import Sigma7Client
from firmware_io.sigma7_auth import load_key

if TYPE_CHECKING:
    from controller.bench import PsmCanConfig, Sigma7TcpMaster
    from controller.device_registry import Opening


class Sigma7Tcp:
    """`sigma7-tcp`: a `Sigma7Client` connected to the device's TCP stream (authenticated with a key)."""

    @staticmethod
    def open(config: Sigma7TcpMaster, arm: int, ctx: Opening) -> Sigma7Client:
        keyed = config.key_file is not None or config.key_env is not None
        key = load_key(config.key_file, config.key_env) if keyed else None
        client = Sigma7Client(config.host, config.port, ctx.clock, watchdog=config.watchdog, key=key)
        client.connect(timeout=config.connect_timeout)
        ctx.opened.callback(client.close)
        return client


class _PartialReadsAreNormal(logging.Filter):
    """python-can's socketcand client warns whenever a TCP read ends inside a frame; at 1 kHz
    that is routine, not news. Its other warnings (bad data, invalid frames) pass."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Got incomplete message")


_SOCKETCAND_LOG = logging.getLogger("can.interfaces.socketcand.socketcand")
_SOCKETCAND_FILTER = _PartialReadsAreNormal()


def _daemon_listens(kwargs: dict[str, Any]) -> None:
    # both clients retry a refused connection for up to 10 s (python-can in a tight loop,
    # logging each try): fail at once instead when nothing listens.
    socket.create_connection((kwargs["host"], int(kwargs["port"])), timeout=2.0).close()


def _socketcand_preflight(kwargs: dict[str, Any]) -> None:
    _daemon_listens(kwargs)
    _SOCKETCAND_LOG.addFilter(_SOCKETCAND_FILTER)  # adding the same filter twice keeps one


_BUS_PREFLIGHT: dict[str, Callable[[dict[str, Any]], None]] = {"socketcand": _socketcand_preflight,
                                                              "ciac-socketcand": _daemon_listens}


class PsmCan:
    """`psm-can`: a `PsmClient` on `can.Bus(**bus)`, wrapped in the opening's bus shim if it has one."""

    @staticmethod
    def open(config: PsmCanConfig, arm: int, ctx: Opening) -> PsmClient:
        kwargs = config.bus.kwargs()
        _BUS_PREFLIGHT.get(config.bus.interface, lambda _: None)(kwargs)
        bus: can.BusABC = can.Bus(**kwargs)
        ctx.opened.callback(bus.shutdown)
        if ctx.wrap_bus is not None:
            bus = ctx.wrap_bus(arm, bus)
        return PsmClient(bus, arm, ctx.clock, kinematics=kinematics)
