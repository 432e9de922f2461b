"""A probe node on a PSM's joint bus: hears what really went on the wire, puts faults on it.

The probe is a third python-can node on the arm's channel (the rig's bus interface:
the in-process lock-step bus or python-can's virtual one), beside the
controller and the PSM emulator, as a bus analyser is on the lab's CAN bus. Every
SETPOINT and COMMAND frame the controller sent is decoded with the arm's own codec
(psm.dbc) and stamped with the simulated time of the tick it was heard in, which is
what the unsafe-command checker reads. It also sends what a sick bus carries: error frames, and
commands from another node (an e-stop, which the PSM firmware answers with its FAULT frame).
"""
from __future__ import annotations

from dataclasses import dataclass

import can

from firmware_io.psm_codec import PsmCodec, SetpointFrame


@dataclass(frozen=True)
class WireCommand:
    """One frame the controller put on the bus: a setpoint (7 values) or a command name.

    `values` is None for a setpoint the codec could not decode (`problem` says why,
    e.g. non_finite): that too reached the PSM."""

    time: float
    arm: int
    kind: str  # "setpoint" or "command"
    values: tuple[float, ...] | None = None
    command: str | None = None
    problem: str | None = None


class BusProbe:
    """Listens on (and can send to) the channel of one arm's bus; `bus_type` is the class
    of the rig's buses (a node of the same in-process interface)."""

    def __init__(self, bus_type: type[can.BusABC], channel: str, arm: int) -> None:
        self.arm = arm
        self.bus = bus_type(channel=channel, fd=True)
        self.codec = PsmCodec(arm)
        self._wanted = (self.codec.setpoint_id, self.codec.command_id)
        self.commands: list[WireCommand] = []
        self.last_setpoint: tuple[float, ...] | None = None  # the newest decodable one

    def drain(self, now: float) -> None:
        """Decode every controller frame heard since the last drain, stamped `now`."""
        recv, decode = self.bus.recv, self.codec.decode
        while (msg := recv(timeout=0)) is not None:
            if msg.is_error_frame or msg.arbitration_id not in self._wanted:
                continue
            frame = decode(msg)
            if msg.arbitration_id == self.codec.setpoint_id:
                if isinstance(frame, SetpointFrame):
                    self.last_setpoint = tuple(frame.position)
                    self.commands.append(WireCommand(now, self.arm, "setpoint", values=self.last_setpoint))
                else:
                    self.commands.append(WireCommand(now, self.arm, "setpoint", problem=str(frame)))
            elif not isinstance(frame, str) and frame is not None:
                self.commands.append(WireCommand(now, self.arm, "command", command=frame.command))

    def send_error_frame(self) -> None:
        self.bus.send(can.Message(is_error_frame=True, is_fd=True, arbitration_id=0, data=b""))

    def send_command(self, command: str, sequence: int = 1) -> None:
        """A COMMAND frame (ENABLE, DISABLE, ESTOP) from this node, e.g. the arm's e-stop."""
        self.bus.send(self.codec.command(sequence, command))

    def close(self) -> None:
        self.bus.shutdown()
