"""The production controller on its real links, with devices a fuzzer can script byte by byte.

`ControllerBed` builds the controller exactly as the lab does (`controller.assembly.
build_controller` on a bench file's model), for one arm or both: a real `Sigma7Client`
connected over TCP on 127.0.0.1 to `RawMaster`, which writes whatever bytes it is told (valid STATE frames,
frames with NaN or bent rotations, garbage), and a real `PsmClient` on a python-can
virtual bus to `ScriptedPsm`, a small firmware that decodes every SETPOINT it receives
with `PsmCodec`, follows it exactly while ENABLED, and answers with STATE every tick and
HEARTBEAT every 10 ms, unless told to go silent, reboot, fault or put error frames on
the bus. `Hand` is what an operator's hand makes a master stream, `Surgemes` what C-IAC
is told the surgeme is. It is much cheaper than pybullet, so a state machine can run thousands of
ticks per example; what it checks is what went on the bus, not physics.
"""
from __future__ import annotations

import itertools
import math
import os
import shutil
import socket
import struct
import tempfile
import zlib
from contextlib import ExitStack
from dataclasses import dataclass, field

import can
import numpy as np

from controller.assembly import build_controller
from controller.bench import PAIRS, BenchConfig, CanBusConfig, PsmCanConfig, Sigma7TcpMaster
from controller.controller import Controller
from controller.surgeme import Surgeme
from firmware_io.clock import SimulatedClock
from firmware_io.psm_codec import CommandFrame, PsmCodec, SetpointFrame
from firmware_io.sigma7_auth import encode_hello
from firmware_io.sigma7_frames import (
    CRC,
    STATE_PAYLOAD,
    TAG_SIZE,
    Buttons,
    FrameType,
    encode_frame,
)
from harness.emulators.sigma7 import open_device_session, settle
from harness.scene import Scene

_runs = itertools.count()


class RawMaster:
    """The sigma.7's end of the TCP link: a loopback listener that writes raw bytes.

    With a pre-shared `key` it opens the authenticated session as the device does (reads
    the controller's HELLO, answers with its own) and tags the frames `state` builds.
    """

    def __init__(self, key: bytes | None = None) -> None:
        self._psk = key
        self.state_key: bytes | None = None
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
        if self._psk is not None:
            nonce, keys, _ = open_device_session(self._conn, self._psk, timeout)
            self.state_key = keys.state
            self.send(encode_hello(nonce))

    def send(self, data: bytes) -> None:
        self._conn.sendall(data)
        self.bytes_sent += len(data)

    def state(self, now: float, values: list[float], buttons: int) -> bytes:
        """A STATE frame (next sequence, device time `now`) of 20 floats, whatever their values."""
        self.sequence += 1
        return encode_frame(FrameType.STATE, self.sequence, now, STATE_PAYLOAD.pack(*values, buttons), self.state_key)

    def forged(self, now: float, values: list[float], buttons: int, tag: bytes) -> bytes:
        """A STATE frame with `tag` in place of its HMAC (and a valid CRC): what an attacker
        without the key can send. Needs an authenticated session."""
        frame = self.state(now, values, buttons)
        body = frame[:-(TAG_SIZE + CRC.size)] + tag
        return body + CRC.pack(zlib.crc32(body))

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

    def __init__(self, bus: can.BusABC, arm: int, q: np.ndarray, jaw: float, boot_time: float = 0.02) -> None:
        self.bus, self.codec = bus, PsmCodec(arm)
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


class Surgemes:
    """The surgeme source C-IAC reads: whatever the last rule set."""

    def __init__(self) -> None:
        self.value: Surgeme | None = None

    def current(self, now: float) -> Surgeme | None:
        return self.value


@dataclass
class Hand:
    """One operator hand on one master: what the next streamed sample says."""

    rotation: np.ndarray
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gripper: float = 0.3
    present: bool = True
    clutch: bool = False
    streaming: bool = True

    def values(self) -> list[float]:
        return [*self.position.tolist(), *self.rotation.ravel().tolist(), *self.velocity.tolist(), 0.0, 0.0, 0.0,
                self.gripper, 0.0]

    def buttons(self) -> int:
        return int((Buttons.PRESENCE if self.present else 0) | (Buttons.CLUTCH if self.clutch else 0))


class ControllerBed:
    """A RawMaster and a ScriptedPsm per arm, and the controller `build_controller` makes of a
    bench naming them (one pair, or both as the dVRK pairs them)."""

    def __init__(self, starts: dict[int, np.ndarray], jaw: float = 0.3, scene: Scene = Scene(),
                 key: bytes | None = None) -> None:
        self.clock = SimulatedClock()
        self.stack = ExitStack()
        self.masters: dict[int, RawMaster] = {}
        self.psms: dict[int, ScriptedPsm] = {}
        try:
            masters, psms = {}, {}
            run = next(_runs)
            key_file = self._key_file(key) if key is not None else None
            for arm, q in sorted(starts.items()):
                side, name = PAIRS[arm]
                self.masters[arm] = master = RawMaster(key)
                self.stack.callback(master.close)
                channel = f"controller-fuzz-{run}-{name}"
                device_bus = can.Bus(interface="virtual", channel=channel, fd=True)
                self.stack.callback(device_bus.shutdown)
                self.psms[arm] = ScriptedPsm(device_bus, arm, q, jaw)
                host, port = master.address
                masters[side] = Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port, key_file=key_file)
                psms[name] = PsmCanConfig(backend="psm-can",
                                          bus=CanBusConfig(interface="virtual", channel=channel, fd=True),
                                          R_camera_psm=scene.T_camera_psm(arm)[:3, :3].tolist())
            self.controller: Controller = build_controller(BenchConfig(masters=masters, psms=psms), self.clock,
                                                           self.stack)
            for master in self.masters.values():
                master.accept()
        except BaseException:
            self.stack.close()
            raise
        self.links = self.controller.links

    def _key_file(self, key: bytes) -> str:
        """The key in a file only its owner may read (as `load_key` demands), removed at close."""
        folder = tempfile.mkdtemp(prefix="ciac-fuzz-key-")
        self.stack.callback(shutil.rmtree, folder)
        path = os.path.join(folder, "sigma7.key")
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(key)
        return path

    def tick(self, period: float, frames: dict[int, bytes | None]) -> dict[int, list[BusSetpoint]]:
        """One lock-step tick of `period` s: each master's bytes, each PSM's frames, `update`;
        the setpoints each PSM received."""
        now = self.clock.advance(period)
        for arm, frame in frames.items():
            if frame:
                self.masters[arm].send(frame)
                settle(self.links[arm].master, self.masters[arm])
        for psm in self.psms.values():
            psm.publish(now)
        self.controller.update(now, period)
        return {arm: psm.receive(now) for arm, psm in self.psms.items()}

    def close(self) -> None:
        self.stack.close()
