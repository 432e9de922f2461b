"""What the real parts alone cost per lock-step tick, with no logic around them.

`harness.benchmarks.lockstep` (`ciac-harness bench`) times a whole run; this measures the
floor under it: per tick, the bytes of both sigma.7 links through loopback TCP (one
encoded state frame each, read without blocking as `Sigma7Client` reads), the joint-bus
frames of both arms through python-can buses of the rig's interface (a setpoint down
and a state up per arm), and the pybullet world with both PSMs (read the joints, command
the motors, step). Whatever the harness's Python does on top can only add to it, so
1 ms divided by the floor bounds the real-time factor of a lock-step run that does these
parts one after the other on this machine (outside a job pool's workers the rig's world
steps beside the controller, which takes most of pybullet's part off the tick's path).
"""
from __future__ import annotations

import itertools
import select
import socket
from collections.abc import Callable
from contextlib import ExitStack
from time import perf_counter

import can
import numpy as np

from firmware_io.psm_codec import PsmCodec
from firmware_io.sigma7 import encode_state
from harness.emulators.psm import PsmWorld, motor_gains
from harness.lockstep.rig import ARMS, hand_state

_channel_ids = itertools.count()


def _median_us(step: Callable[[], None], ticks: int) -> float:
    for _ in range(ticks // 10):  # warm caches and buffers first
        step()
    times = []
    for _ in range(ticks):
        t0 = perf_counter()
        step()
        times.append(perf_counter() - t0)
    return float(np.median(times) * 1e6)


def _tcp_pair(stack: ExitStack) -> tuple[socket.socket, socket.socket]:
    listener = stack.enter_context(socket.create_server(("127.0.0.1", 0)))
    client = stack.enter_context(socket.create_connection(listener.getsockname()))
    server = stack.enter_context(listener.accept()[0])
    server.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    client.setblocking(False)
    return server, client


def measure_floor(ticks: int = 5000, bus_interface: str = "ciac-lockstep") -> dict[str, float]:
    """Median µs per tick of each real part (both arms), their sum and the bound it sets."""
    with ExitStack() as stack:
        links = [_tcp_pair(stack) for _ in ARMS]
        frame = encode_state(hand_state(np.zeros(3), np.zeros(3)))

        received = [0]

        def tcp() -> None:
            for server, client in links:
                server.sendall(frame)
                try:
                    while chunk := client.recv(65536):  # drain until the read would block
                        received[0] += len(chunk)
                except BlockingIOError:
                    pass

        buses = []
        for arm in ARMS:
            channel = f"ciac-floor{next(_channel_ids)}"
            controller_side, device_side = (can.Bus(interface=bus_interface, channel=channel, fd=True) for _ in range(2))
            stack.callback(controller_side.shutdown)
            stack.callback(device_side.shutdown)
            codec = PsmCodec(arm)
            buses.append((controller_side, device_side, codec.setpoint(1, [0.0] * 7), codec.state(1, [0.0] * 7, [0.0] * 7)))

        def bus() -> None:
            for controller_side, device_side, setpoint, state in buses:
                controller_side.send(setpoint)
                device_side.send(state)
                if device_side.recv(timeout=0) is None or controller_side.recv(timeout=0) is None:
                    raise RuntimeError(f"the {bus_interface} joint bus lost a frame")

        world = stack.enter_context(PsmWorld())
        target = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.3]

        gains = motor_gains()  # the emulated firmware's

        def physics() -> None:
            for arm in ARMS:
                world.joint_states(arm)
                world.command_positions(arm, target, *gains)
            world.step()  # the commands, the step and the reads, pybullet's own calls (in C)

        floor = {f"floor_{name}_us": _median_us(step, ticks) for name, step in
                 (("tcp", tcp), ("bus", bus), ("physics", physics))}
        sent = len(frame) * len(links) * (ticks + ticks // 10)
        clients = [client for _, client in links]
        while received[0] < sent:  # what loopback had not handed over yet when a tick read
            readable = select.select(clients, [], [], 1.0)[0]
            if not readable:
                raise RuntimeError(f"loopback TCP delivered {received[0]} of {sent} bytes")
            received[0] += sum(len(client.recv(65536)) for client in readable)
    total = sum(floor.values())
    floor["floor_total_us"] = total
    floor["floor_real_time_factor_bound"] = 1000.0 / total
    return floor
