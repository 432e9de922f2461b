"""python-can's bus options as a bench file writes them: the interfaces allowed, what each needs, and
which options name a network peer.

A PSM's `bus:` goes to `can.Bus(**bus)` as it stands, so whatever python-can takes is
allowed, within three rules checked here for the bench schema (controller.bench):
an interface that sends onto the network is refused (FORBIDDEN_INTERFACES); an interface
gets what it needs (INTERFACE_NEEDS: a socketcand daemon's address, socketcan's CAN FD);
and no bus reaches a network peer off loopback, since a python-can link has no
authentication. `NETWORK_OPTIONS` classifies every python-can interface by the options
that name a peer; a python-can release with a new interface fails
tests/test_bench_config.py until it is classified here.
"""
from __future__ import annotations

import ipaddress
import math
import urllib.parse
from typing import Any

import can

from firmware_io.net import is_loopback

#: python-can interfaces a bench may not use: udp_multicast sends onto the network
FORBIDDEN_INTERFACES = {"udp_multicast": "it sends every frame onto the network; use socketcand on 127.0.0.1"}
#: Every other python-can interface (can.interfaces.VALID_INTERFACES; a test keeps this
#: complete) -> its options that name a network peer: "host" (the value is a host name or
#: address) or "url" (a serial port that pyserial's serial_for_url also opens as
#: socket://host:port or rfc2217://host:port). Each must be loopback. An empty entry: the
#: interface reaches no network from its options (USB or PCI adapters, kernel interfaces,
#: in-process buses; a vendor's Ethernet gateway is set up in its driver, not here).
NETWORK_OPTIONS: dict[str, dict[str, str]] = {
    "socketcand": {"host": "host"},
    "ciac-socketcand": {"host": "host"},  # firmware_io.socketcand_bus: the same protocol
    "slcan": {"channel": "url"},
    "serial": {"channel": "url"},
    "robotell": {"channel": "url"},
    "seeedstudio": {},  # serial.Serial: a device path, never a URL
    **{name: {} for name in ("canalystii", "cantact", "ciac-lockstep", "etas", "gs_usb", "iscan", "ixxat",
                             "kvaser", "neousys", "neovi", "nican", "nixnet", "pcan", "socketcan", "systec",
                             "usb2can", "vector", "virtual")},
}
#: option names that, on an interface missing from NETWORK_OPTIONS, are taken to name a host
HOST_LIKE_OPTIONS = frozenset({"host", "hostname", "ip", "address", "server", "remote", "url"})
#: pyserial URL schemes that open no socket, and those that wrap another port or URL
_LOCAL_SCHEMES, _WRAPPING_SCHEMES = frozenset({"loop", "hwgrep", "cp2110"}), frozenset({"spy", "alt"})


def serial_url_host(port: str) -> str | None:
    """The host a pyserial port name connects to (socket://host:port, rfc2217://...), or None
    for a local port (a device path, loop://, hwgrep://; spy:// and alt:// wrap another port)."""
    while "://" in port:
        scheme, rest = port.split("://", 1)
        if scheme.lower() in _WRAPPING_SCHEMES:
            port = rest
            continue
        if scheme.lower() in _LOCAL_SCHEMES:
            return None
        return urllib.parse.urlsplit("//" + rest).hostname or rest
    return None


def _ip_address(value: str) -> str | None:
    """The IP address in `value`, with or without a port (10.0.0.5, 10.0.0.5:80, [::1]:80, fe80::1)."""
    for candidate in (value, value.rsplit(":", 1)[0]):
        try:
            return str(ipaddress.ip_address(candidate.strip("[]")))
        except ValueError:
            continue
    return None


def network_peers(interface: str, options: dict[str, Any]) -> list[tuple[str, str]]:
    """(option, host) for every network peer that the python-can `options` of `interface` name.

    A classified interface is read by its NETWORK_OPTIONS entry. On one missing from the
    table, any URL, any IP address and any value of a HOST_LIKE_OPTIONS option counts.
    """
    kinds = NETWORK_OPTIONS.get(interface)
    peers = []
    for option, value in options.items():
        if not isinstance(value, str):
            continue
        if kinds is not None:
            kind = kinds.get(option)
        elif "://" in value:
            kind = "url"
        else:
            kind = "host" if option in HOST_LIKE_OPTIONS or _ip_address(value) else None
        host = (_ip_address(value) or value) if kind == "host" else serial_url_host(value) if kind == "url" else None
        if host is not None:
            peers.append((option, host))
    return peers
#: what an interface needs beyond `interface` and `channel` (None: any value)
INTERFACE_NEEDS: dict[str, dict[str, Any]] = {
    "socketcand": {"host": None, "port": None},
    "ciac-socketcand": {"host": None, "port": None},
    "socketcan": {"fd": True},  # the joint bus is CAN FD: 32-byte SETPOINT, 64-byte STATE
}


def number_problem(value: Any) -> str | None:
    """Why a number among python-can's options is refused (NaN, inf, negative), or None.

    python-can's numeric options (bitrates, queue sizes, timeouts, filter ids) are all >= 0.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not math.isfinite(value):
        return f"{value} is not a finite number"
    return f"{value} is negative; python-can's numeric options are >= 0" if value < 0 else None


def numbers(value: Any, path: str) -> list[tuple[str, Any]]:
    """(dotted path, number) for every number in a python-can option (lists and mappings walked)."""
    if isinstance(value, dict):
        return [n for key, item in value.items() for n in numbers(item, f"{path}.{key}")]
    if isinstance(value, (list, tuple)):
        return [n for i, item in enumerate(value) for n in numbers(item, f"{path}.{i}")]
    return [(path, value)]


def interface_problem(interface: str) -> str | None:
    """Why a bench may not name python-can `interface` (forbidden, or unknown to python-can), or None."""
    if interface in FORBIDDEN_INTERFACES:
        return f"python-can interface {interface!r} is not allowed: {FORBIDDEN_INTERFACES[interface]}"
    if interface not in can.VALID_INTERFACES:
        return f"unknown python-can interface {interface!r}; known: {', '.join(sorted(can.VALID_INTERFACES))}"
    return None


def option_problem(interface: str, kwargs: dict[str, Any]) -> tuple[str | None, str] | None:
    """(option path, what is wrong) of the first bad option in `kwargs`, or None: what the
    interface needs is there, every number is finite and >= 0, every peer is local. The path
    is None when the bus as a whole lacks something."""
    for key, wanted in INTERFACE_NEEDS.get(interface, {}).items():
        if key not in kwargs or (wanted is not None and kwargs[key] != wanted):
            shown = f"{key}: {str(wanted).lower()}" if wanted is not None else key
            return None, f"interface {interface} needs {shown}"
    for key, value in kwargs.items():
        for path, number in numbers(value, key):
            problem = number_problem(number)
            if problem is not None:
                return path, problem
    port = kwargs.get("port")
    if port is not None and (isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535):
        return "port", f"{port!r} is not a TCP/UDP port (an integer 1 to 65535)"
    for option, host in network_peers(interface, kwargs):
        if not is_loopback(host):
            return option, (f"{kwargs[option]} is not loopback: a python-can bus stays on this machine "
                            "(127.0.0.0/8, ::1, localhost) since its link has no authentication; run the "
                            "daemon or serial bridge locally, or tunnel it")
    return None
