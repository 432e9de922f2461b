"""The production controller on its real links, with devices a fuzzer can script byte by byte.

`ControllerBed` builds the controller exactly as the lab does (`controller.bench.
build_controller` on a bench file's model): a real `Sigma7Client` connected over TCP on
127.0.0.1 to `RawMaster`, which writes whatever bytes it is told (valid STATE frames,
frames with NaN or bent rotations, garbage), and a real `PsmClient` on a python-can
virtual bus to `ScriptedPsm`, a small firmware that decodes every SETPOINT it receives
with `PsmCodec`, follows it exactly while ENABLED, and answers with STATE every tick and
HEARTBEAT every 10 ms, unless told to go silent, reboot, fault or put error frames on
the bus. It is much cheaper than pybullet, so a state machine can run thousands of
ticks per example; what it checks is what went on the bus, not physics.
"""
from __future__ import annotations

import itertools
import math
import socket
import struct
from contextlib import ExitStack
from dataclasses import dataclass

import can
import numpy as np

from controller.bench import (
    BenchConfig,
    CanBusConfig,
    PsmCanConfig,
    Sigma7TcpMaster,
    build_controller,
)
from controller.controller import Controller
from firmware_io.clock import SimulatedClock
from firmware_io.psm_codec import CommandFrame, PsmCodec, SetpointFrame
from firmware_io.sigma7_frames import STATE_PAYLOAD, FrameType, encode_frame
from harness.emulate import R_camera_psm
from harness.emulators.sigma7 import settle
from harness.scene import Scene

ARM = 1
_runs = itertools.count()


class RawMaster:
    """The sigma.7's end of the TCP link: a loopback listener that writes raw bytes."""

    def __init__(self) -> None:
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(1)
        self.address: tuple[str, int] = self._listener.getsockname()[:2]
        self._conn: socket.socket | None = None
        self.bytes_sent = 0  # what `harness.emulators.sigma7.settle` waits for
        self.sequence = 0

    def accept(self, timeout: float = 2.0) -> None:
        self._listener.settimeout(timeout)
        self._conn, _ = self._listener.accept()
        self._conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def send(self, data: bytes) -> None:
        self._conn.sendall(data)
        self.bytes_sent += len(data)

    def state(self, now: float, values: list[float], buttons: int) -> bytes:
        """A STATE frame (next sequence, device time `now`) of 20 floats, whatever their values."""
        self.sequence += 1
        return encode_frame(FrameType.STATE, self.sequence, now, STATE_PAYLOAD.pack(*values, buttons))

    def close(self) -> None:
        for sock in (self._conn, self._listener):
            if sock is not None:
                sock.close()


@dataclass
class BusSetpoint:
    time: float
    position: tuple[float, ...]  # 6 joints then jaw, as decoded from the bus
    measured: tuple[float, ...]  # what the PSM reported on this tick (joints then jaw)


class ScriptedPsm:
    """A PSM firmware reduced to its bus behaviour: BOOT, DISABLED, ENABLED, FAULT."""

    def __init__(self, bus: can.BusABC, q: np.ndarray, jaw: float, boot_time: float = 0.02) -> None:
        self.bus, self.codec = bus, PsmCodec(ARM)
        self.state = "DISABLED"
        self.position = [*np.asarray(q, dtype=float).tolist(), float(jaw)]
        self.boot_time, self._boot_until = boot_time, -math.inf
        self.offset = [0.0] * 7  # encoder minus setpoint: an arm pushed off its setpoint
        self.heartbeats = True
        self.feedback = True
        self._state_seq = self._counter = 0
        self._next_heartbeat = -math.inf
        self.last_heartbeat: tuple[float, str | None] = (-math.inf, None)  # (time, state) of the latest sent
        self.commands: list[tuple[float, str]] = []

    def publish(self, now: float) -> None:
        """Boot progress, then STATE (every tick) and HEARTBEAT (every 10 ms) as configured."""
        if self.state == "BOOT" and now >= self._boot_until:
            self.state = "DISABLED"
        if self.feedback:
            self._state_seq += 1
            self.bus.send(self.codec.state(self._state_seq, self.measured, [0.0] * 7))
        if self.heartbeats and now >= self._next_heartbeat:
            self._counter += 1
            self.bus.send(self.codec.heartbeat(self._counter, self.state))
            self._next_heartbeat, self.last_heartbeat = now + 0.010, (now, self.state)

    @property
    def measured(self) -> list[float]:
        return [p + o for p, o in zip(self.position, self.offset)]

    def receive(self, now: float) -> list[BusSetpoint]:
        """Every frame the controller sent since the last call; the setpoints among them."""
        setpoints = []
        while (msg := self.bus.recv(timeout=0)) is not None:
            frame = self.codec.decode(msg)
            if isinstance(frame, SetpointFrame):
                setpoints.append(BusSetpoint(now, frame.position, tuple(self.measured)))
                if self.state == "ENABLED":
                    self.position = list(frame.position)
            elif isinstance(frame, CommandFrame):
                self.commands.append((now, frame.command))
                if frame.command == "ENABLE" and self.state == "DISABLED":
                    self.state = "ENABLED"
                elif frame.command in ("DISABLE", "ESTOP") and self.state in ("ENABLED", "FAULT"):
                    self.state = "DISABLED"
        return setpoints

    def fault(self, code: str) -> None:
        self.state = "FAULT"
        self.bus.send(self.codec.fault(code, 0, 0.7))

    def reboot(self, now: float) -> None:
        self.state, self._boot_until = "BOOT", now + self.boot_time
        self._state_seq = self._counter = 0
        self.offset = [0.0] * 7
        self._next_heartbeat = -math.inf  # the BOOT heartbeat goes out at once

    def error_frame(self, error_class: int) -> None:
        self.bus.send(can.Message(arbitration_id=error_class, is_error_frame=True, is_extended_id=False,
                                  data=struct.pack("<Q", error_class)))

    def push(self, joint: int, amount: float) -> None:
        """An external force holds one joint `amount` off its setpoint (seen on the encoders)."""
        self.offset[joint] += amount


class ControllerBed:
    """RawMaster + ScriptedPsm + the controller `build_controller` makes of a bench naming them."""

    def __init__(self, q: np.ndarray, jaw: float = 0.3, scene: Scene = Scene()) -> None:
        self.clock = SimulatedClock()
        self.stack = ExitStack()
        try:
            self.master = RawMaster()
            self.stack.callback(self.master.close)
            channel = f"controller-fuzz-{next(_runs)}"
            device_bus = can.Bus(interface="virtual", channel=channel, fd=True)
            self.stack.callback(device_bus.shutdown)
            self.psm = ScriptedPsm(device_bus, q, jaw)
            host, port = self.master.address
            bench = BenchConfig(
                masters={"right": Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port)},
                psms={"psm1": PsmCanConfig(backend="psm-can",
                                           bus=CanBusConfig(interface="virtual", channel=channel, fd=True),
                                           R_camera_psm=R_camera_psm(scene, ARM).tolist())},
            )
            self.controller: Controller = build_controller(bench, self.clock, self.stack)
            self.master.accept()
        except BaseException:
            self.stack.close()
            raise
        self.link = self.controller.links[ARM]
        self.client = self.link.master

    def tick(self, period: float, frame: bytes | None) -> list[BusSetpoint]:
        """One lock-step tick of `period` s: master bytes, PSM frames, `update`; the setpoints sent."""
        now = self.clock.advance(period)
        if frame:
            self.master.send(frame)
            settle(self.client, self.master)
        self.psm.publish(now)
        self.controller.update(now, period)
        return self.psm.receive(now)

    def close(self) -> None:
        self.stack.close()
