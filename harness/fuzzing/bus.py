"""Seeded fuzzing of the PSM joint bus: `PsmCodec.decode` and `PsmClient.poll` on a real bus.

Frames are drawn around both arms' ids: intact frames of every kind from the codec's
own encoders, bit flips of them, random bytes at a real id, wrong lengths and
truncations, NaN/inf payloads, out-of-range enums, replayed frames, random and
extended ids, remote frames and (client path) CAN error frames. Each frame's expected outcome comes from
`bus_reference.reference_decode`, an oracle written from psm.dbc's layout with `struct`
alone (no codec), so a decoder that let a corrupted frame through, dropped a good one or
misread a value disagrees with it and the disagreement is reported.

The client half sends the same kind of traffic over a python-can virtual bus in
batches, polls a real `PsmClient` after each batch, and checks its counters and
`measured_js` against a model of the client's documented rules (sequence freshness,
frozen heartbeats, BOOT restarting sequences, FAULT frames). Violations are collected,
never raised, so one run reports them all; `BusFuzzReport.ok` is what tests assert.
"""
from __future__ import annotations

import itertools
import math
import random
import struct
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import can

from firmware_io.clock import SimulatedClock
from firmware_io.psm_bus import PsmClient, PsmNotReady
from firmware_io.psm_codec import PsmCodec
from harness.fuzzing.bus_reference import (
    COMMANDS,
    FAULT_CODES,
    ROBOT_STATES,
    ClientModel,
    as_tuple,
    reference_decode,
)

MUTATIONS = ("intact", "bit_flip", "random_bytes", "wrong_length", "truncate", "non_finite", "bad_enum",
             "random_id", "extended_id", "remote", "other_arm", "replay", "error_frame")
_F32 = struct.Struct("<f")
_NON_FINITE = (math.nan, math.inf, -math.inf)
_MAX_REPORTED = 20  # violations kept in full; the rest are only counted


class FrameSource:
    """Seeded mutated traffic for `arm`; `draw()` returns (mutation, message)."""

    def __init__(self, arm: int, seed: int, error_frames: bool = True) -> None:
        self.arm = arm
        self.rng = random.Random(seed)
        self.codecs = {a: PsmCodec(a) for a in (1, 2)}
        self.mutations = MUTATIONS if error_frames else MUTATIONS[:-1]
        self._seq = itertools.count(1)
        self._last: can.Message | None = None

    def _values(self, n: int) -> list[float]:
        return [self.rng.uniform(-2.0, 2.0) for _ in range(n)]

    def valid(self, arm: int | None = None) -> can.Message:
        """An intact frame of any kind from the codec's encoders, sequences mostly increasing."""
        codec, rng = self.codecs[arm or self.arm], self.rng
        kind = rng.choices(("state", "heartbeat", "fault", "setpoint", "command"), (8, 4, 1, 1, 1))[0]
        seq = next(self._seq) if rng.random() < 0.9 else rng.randrange(65536)
        if kind == "state":
            return codec.state(seq, self._values(7), self._values(7))
        if kind == "heartbeat":
            return codec.heartbeat(seq, rng.choice(ROBOT_STATES))
        if kind == "fault":
            code, joint = rng.choice(tuple(FAULT_CODES.values())), rng.choice((None, *range(7)))
            return codec.fault(code, joint, rng.uniform(-5, 5))
        if kind == "setpoint":
            return codec.setpoint(seq, self._values(7))
        return codec.command(seq, rng.choice(tuple(COMMANDS.values())))

    def draw(self) -> tuple[str, can.Message]:
        rng = self.rng
        mutation = rng.choice(self.mutations)
        if mutation == "other_arm":
            return mutation, self.valid(3 - self.arm)
        if mutation == "replay" and self._last is not None:  # a duplicate: stale sequence or frozen heartbeat
            return mutation, self._last
        if mutation == "error_frame":
            return mutation, can.Message(arbitration_id=rng.randrange(0x200), is_error_frame=True, is_extended_id=False,
                                         data=rng.randbytes(8))
        msg = self._last = self.valid()
        data, offset = bytearray(msg.data), msg.arbitration_id % 0x100
        if mutation == "bit_flip":
            for bit in rng.sample(range(len(data) * 8), rng.randint(1, 4)):
                data[bit // 8] ^= 1 << (bit % 8)
        elif mutation == "random_bytes":
            data = bytearray(rng.randbytes(len(data)))
        elif mutation == "wrong_length":
            data = bytearray(rng.randbytes(rng.choice((0, 1, 7, 9, 12, 16, 20, 24, 31, 33, 48, 63, 64))))
        elif mutation == "truncate":
            del data[rng.randrange(len(data)):]
        elif mutation == "non_finite" and offset in (0x10, 0x20):
            floats = 14 if offset == 0x20 else 7
            _F32.pack_into(data, 2 + 4 * rng.randrange(floats), rng.choice(_NON_FINITE))
        elif mutation == "bad_enum" and offset == 0x00:
            data[2] = rng.choice((0, 4, 5, 17, 255))  # COMMAND: 1-3 are defined
        elif mutation == "bad_enum" and offset == 0x30:
            data[1] = rng.randrange(4, 256)  # HEARTBEAT: states 0-3 are defined
        arbitration_id, extended, remote = msg.arbitration_id, False, False
        if mutation == "random_id":
            arbitration_id = rng.randrange(0x80, 0x280)
        elif mutation == "extended_id":
            extended = True
        elif mutation == "remote":
            remote, data = True, bytearray()
        return mutation, can.Message(arbitration_id=arbitration_id, data=bytes(data), is_extended_id=extended,
                                     is_remote_frame=remote, dlc=len(data) if not remote else 8,
                                     is_fd=not remote, bitrate_switch=not remote)


@dataclass
class BusFuzzReport:
    """Counts of one run: what was sent, what came out, and every disagreement found."""

    frames: int = 0
    mutations: Counter = field(default_factory=Counter)
    outcomes: Counter = field(default_factory=Counter)  # accepted kinds, "ignored", reject reasons
    client_polls: int = 0
    client_rejected: Counter = field(default_factory=Counter)
    client_bus_errors: int = 0
    client_states: int = 0
    violations: Counter = field(default_factory=Counter)  # by kind
    examples: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not +self.violations

    def summary(self) -> str:
        """One line of counts (what CI prints)."""
        rejects = sum(n for k, n in self.client_rejected.items())
        return (f"bus fuzz: {self.frames} frames ({self.frames - self.mutations['intact']} mutated), "
                f"{self.client_polls} polls; client rejects {rejects} in {len(+self.client_rejected)} reasons, "
                f"{self.client_bus_errors} error frames, {self.client_states} fresh states; "
                f"violations {sum(self.violations.values())}")

    def violation(self, kind: str, text: str) -> None:
        self.violations[kind] += 1
        if len(self.examples) < _MAX_REPORTED:
            self.examples.append(f"{kind}: {text}")


def _check_client(report: BusFuzzReport, client: PsmClient, model: ClientModel, now: float, where: str) -> None:
    problems: list[tuple[str, str]] = []
    if +client.rejected != +model.rejected:
        problems.append(("counts", f"rejected {dict(client.rejected)} != {dict(model.rejected)}"))
    if client.bus_errors != model.bus_errors:
        problems.append(("counts", f"bus_errors {client.bus_errors} != {model.bus_errors}"))
    if client.robot_state != model.robot_state:
        problems.append(("robot_state", f"{client.robot_state} != {model.robot_state}"))
    fault = None if client.fault is None else (client.fault.code, client.fault.joint, client.fault.value)
    if fault != model.fault:
        problems.append(("fault", f"{fault} != {model.fault}"))
    if client.heartbeat_age() != now - model.heartbeat_time:
        problems.append(("heartbeat_time", f"age {client.heartbeat_age()}"))
    try:
        js = client.measured_js()
    except PsmNotReady:
        js = None
    if js is None and model.state is not None:
        problems.append(("measured_js_missing", "PsmNotReady although a fresh STATE arrived"))
    elif js is not None and model.state is None:
        problems.append(("measured_js_after_boot", "a joint state from before the PSM's BOOT heartbeat "
                         "(or none at all) is still returned"))
    elif js is not None:
        values = [*js.position.tolist(), js.jaw, *js.velocity.tolist(), js.jaw_velocity]
        if not all(map(math.isfinite, values)):
            problems.append(("non_finite", f"measured_js {values}"))
        _, _, position, velocity = model.state
        if values != [*position[:6], position[6], *velocity[:6], velocity[6]] or js.timestamp != model.state_time:
            problems.append(("measured_js_value", "differs from the last fresh STATE"))
    for kind, problem in problems:
        report.violation(f"client_{kind}", f"{where}: {problem}")


def run_bus_fuzz(frames: int = 100_000, seed: int = 0, arm: int = 1, max_batch: int = 200) -> BusFuzzReport:
    """`frames` mutated frames, each decoded by `PsmCodec.decode` and then sent on a virtual bus
    to a `PsmClient` polled after every batch of 1..`max_batch` frames; returns the counts."""
    report = BusFuzzReport()
    source, codec = FrameSource(arm, seed), PsmCodec(arm)
    rng = random.Random(seed + 1)
    channel = f"bus-fuzz-{seed}-{arm}-{id(report)}"
    clock = SimulatedClock()
    device = can.Bus(interface="virtual", channel=channel, fd=True, receive_own_messages=False)
    bus = can.Bus(interface="virtual", channel=channel, fd=True, receive_own_messages=False)
    try:
        client, model = PsmClient(bus, arm, clock), ClientModel(arm)
        while report.frames < frames:
            now = clock.advance(0.001)
            batch = [source.draw() for _ in range(min(rng.randint(1, max_batch), frames - report.frames))]
            for mutation, msg in batch:
                report.frames += 1
                report.mutations[mutation] += 1
                _check_decode(report, codec, arm, mutation, msg)
                device.send(msg)
                model.feed(msg, now)
            try:
                client.poll()
            except Exception as error:  # noqa: BLE001 - the property is that nothing raises
                report.violation("exception", f"PsmClient.poll raised {type(error).__name__}: {error}")
            report.client_polls += 1
            _check_client(report, client, model, now, f"poll {report.client_polls}")
        report.client_rejected, report.client_bus_errors = Counter(client.rejected), client.bus_errors
        report.client_states = report.outcomes["StateFrame"] - client.rejected["stale_sequence"]
    finally:
        device.shutdown()
        bus.shutdown()
    return report


def _check_decode(report: BusFuzzReport, codec: PsmCodec, arm: int, mutation: str, msg: can.Message) -> None:
    try:
        got = as_tuple(codec.decode(msg))
    except Exception as error:  # noqa: BLE001
        report.violation("exception", f"PsmCodec.decode raised {type(error).__name__}: {error} on {mutation} {msg}")
        return
    if mutation == "error_frame":  # its id is an error class: never a frame of this arm
        report.outcomes[got if isinstance(got, str) else "decoded"] += 1
        if got != "error_frame":
            report.violation("error_frame_as_data", f"PsmCodec.decode read an error frame as {got!r}: {msg}")
        return
    expected = reference_decode(arm, msg)
    report.outcomes["ignored" if got is None else got if isinstance(got, str) else got[0]] += 1
    if got != expected:
        report.violation("decode_mismatch", f"{mutation} {msg}: {got!r}, expected {expected!r}")
    elif isinstance(got, tuple) and not all(math.isfinite(v) for v in _floats(got)):
        report.violation("non_finite", f"PsmCodec.decode of {mutation} {msg} returned a non-finite value: {got!r}")


def _floats(frame: tuple[Any, ...]) -> list[float]:
    out: list[float] = []
    for item in frame[1:]:
        if isinstance(item, tuple):
            out.extend(item)
        elif isinstance(item, float):
            out.append(item)
    return out
