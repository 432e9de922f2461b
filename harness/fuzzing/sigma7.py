"""Seeded fuzzing of the sigma.7 stream decoder through its public interface.

Independent of tests/test_sigma7_fuzz.py (which flips bits, truncates and inserts
garbage): here each mutation targets one field of a frame and re-seals it with a
valid CRC (and, under a key, a valid HMAC tag unless the tag is the target), so the
decoder must reject it on that field alone, and the count of each reason is known in
advance (exactly, or as a lower bound for the framing reasons, see FRAMING): a wrong
version, type or length field, a bad CRC, a forged tag, NaN/inf in the payload or
the timestamp, bent rotations, undefined buttons, duplicate and replayed sequences,
stale timestamps, garbage between frames; and, without a known reason, bit flips
anywhere and frames cut short. The stream is fed in random chunk sizes (down to one
byte), plain and authenticated. The frames that survived intact, and only those, must
come out in order, each with finite fields and an orthonormal rotation.
"""
from __future__ import annotations

import hmac
import math
import random
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from firmware_io.sigma7_frames import (
    AUTH_FLAG,
    CRC,
    HEADER,
    STATE_PAYLOAD,
    TAG_SIZE,
    FrameType,
    StreamDecoder,
)

#: mutation -> the reject reason it must cause (None: the frame must come out)
MUTATIONS: dict[str, str | None] = {
    "intact": None,
    "version": "bad_version",
    "type": "bad_type",
    "length": "bad_length",
    "crc": "bad_crc",
    "payload_non_finite": "non_finite",
    "timestamp_non_finite": "non_finite",
    "bad_rotation": "bad_rotation",
    "bad_buttons": "bad_buttons",
    "duplicate": "duplicate_sequence",
    "replay": "old_sequence",
    "stale_timestamp": "stale_timestamp",
    "forged_tag": "bad_tag",  # keyed streams only
    "garbage": None,  # bytes without a magic between two frames: skipped
    "bit_flip": "",  # 1-3 bits anywhere: refused, for a reason that depends on where they fell
    "truncate": "",  # the frame cut short and the next one following: refused
}
ORTHONORMAL = 1e-6
#: reasons judged before the CRC: after a rejected frame the decoder rescans from the byte
#: after its magic, and two bytes "S7" inside a payload then count once more, so these
#: counts are at least the injected ones; the reasons judged on a sealed frame are exact
FRAMING = ("bad_version", "bad_type", "bad_length", "bad_crc")


@dataclass
class Sigma7FuzzReport:
    frames: int = 0
    mutations: Counter = field(default_factory=Counter)
    expected: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    accepted: int = 0
    feeds: int = 0
    violations: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not +self.violations

    def summary(self) -> str:
        """One line of counts (what CI prints)."""
        return (f"sigma7 field fuzz: {self.frames} frames ({self.frames - self.mutations['intact']} mutated) "
                f"in {self.feeds} feeds; accepted {self.accepted}, rejected {sum(self.rejected.values())} in "
                f"{len(+self.rejected)} reasons; violations {sum(self.violations.values())}")

    def violation(self, kind: str, text: str) -> None:
        self.violations[kind] += 1
        if len(self.examples) < 20:
            self.examples.append(f"{kind}: {text}")


def _seal(body: bytes, key: bytes | None) -> bytes:
    """`body` (header + payload) with its tag under `key` and its CRC."""
    if key is not None:
        body += hmac.digest(key, body, "sha256")
    return body + CRC.pack(zlib.crc32(body))


def _stream(rng: random.Random, frames: int, key: bytes | None, report: Sigma7FuzzReport) -> tuple[bytes, list[int]]:
    """The mutated stream and the sequence numbers that must come out of it."""
    kinds = [k for k in MUTATIONS if key is not None or k != "forged_tag"]
    rotations = Rotation.random(256, random_state=rng.randrange(2**32)).as_matrix().reshape(256, 9)
    ftype = int(FrameType.STATE) | (AUTH_FLAG if key is not None else 0)
    chunks, expected, intact = [], [], []
    last_ts = 0.0
    for seq in range(1, frames + 1):
        kind = "intact" if not intact else rng.choice(kinds)
        report.mutations[kind] += 1
        if kind in ("duplicate", "replay"):
            chunks.append(intact[-1] if kind == "duplicate" else rng.choice(intact[-50:-1] or intact[:1]))
            if kind == "replay" and chunks[-1] is intact[-1]:
                kind = "duplicate"
            report.expected[MUTATIONS[kind]] += 1
            continue
        if kind == "garbage":
            chunks.append(bytes(b if b != 0x53 else 0x00 for b in rng.randbytes(rng.randint(1, 300))))
            continue
        values = [rng.uniform(-1.0, 1.0) for _ in range(20)]
        values[3:12] = rotations[rng.randrange(256)].tolist()
        buttons = rng.randrange(16)
        ts = last_ts + 1e-3
        if kind == "payload_non_finite":
            values[rng.randrange(20)] = rng.choice((math.nan, math.inf, -math.inf))
        elif kind == "timestamp_non_finite":
            ts = rng.choice((math.nan, math.inf, -math.inf))
        elif kind == "bad_rotation":
            values[3 + rng.randrange(9)] += rng.choice((1e-4, -0.1, 2.0))
        elif kind == "bad_buttons":
            buttons = rng.randrange(16, 2**32)
        elif kind == "stale_timestamp":
            ts = last_ts - rng.uniform(1e-6, 1.0)
        payload = STATE_PAYLOAD.pack(*values, buttons)
        header = HEADER.pack(b"S7", 1, ftype, len(payload), seq, ts)
        if kind == "version":
            header = header[:2] + bytes([rng.choice((0, 2, 7, 255))]) + header[3:]
        elif kind == "type":
            header = header[:3] + bytes([ftype ^ rng.choice((0x01, 0x02, AUTH_FLAG))]) + header[4:]
        elif kind == "length":
            header = header[:4] + struct.pack("<H", rng.choice((0, 1, 163, 165, 0xFFFF))) + header[6:]
        frame = _seal(header + payload, key)
        if kind == "bit_flip":  # CRC-32 detects every error of up to 3 bits
            flipped = bytearray(frame)
            for bit in rng.sample(range(len(frame) * 8), rng.randint(1, 3)):
                flipped[bit // 8] ^= 1 << (bit % 8)
            frame = bytes(flipped)
        elif kind == "truncate":  # at least the CRC cut off, or the next byte could complete the frame
            frame = frame[:rng.randrange(1, len(frame) - CRC.size)]
        elif kind == "crc":
            frame = frame[:-4] + bytes(b ^ m for b, m in zip(frame[-4:], rng.randbytes(3) + b"\x01"))
        elif kind == "forged_tag":
            body = frame[:-(TAG_SIZE + CRC.size)] + rng.randbytes(TAG_SIZE)
            frame = body + CRC.pack(zlib.crc32(body))
        chunks.append(frame)
        if kind == "intact":
            intact.append(frame)
            expected.append(seq)
            last_ts = ts
        elif MUTATIONS[kind]:
            report.expected[MUTATIONS[kind]] += 1
    return b"".join(chunks), expected


def _check_state(report: Sigma7FuzzReport, state: object) -> None:
    values = [*state.position, *state.rotation.ravel(), *state.linear_velocity, *state.angular_velocity,
              state.gripper_angle, state.gripper_velocity, state.timestamp]
    if not all(map(math.isfinite, values)):
        report.violation("non_finite", f"state {state.sequence}: {values}")
        return
    R = np.asarray(state.rotation)
    if np.linalg.norm(R.T @ R - np.eye(3)) >= ORTHONORMAL or np.linalg.det(R) <= 0.0:
        report.violation("bad_rotation", f"state {state.sequence} passed with R = {R.tolist()}")


def run_sigma7_fuzz(frames: int = 100_000, seed: int = 0, key: bytes | None = None) -> Sigma7FuzzReport:
    """`frames` frames (most mutated) through one `StreamDecoder`, fed in random chunks."""
    report = Sigma7FuzzReport(frames=frames)
    rng = random.Random(seed)
    data, expected = _stream(rng, frames, key, report)
    decoder = StreamDecoder(FrameType.STATE, key=key)
    out, pos = [], 0
    while pos < len(data):
        size = rng.choice((1, rng.randint(2, 64), rng.randint(65, 8192)))
        try:
            out += decoder.feed(data[pos:pos + size])
        except Exception as error:  # noqa: BLE001 - the property is that nothing raises
            report.violation("exception", f"feed raised {type(error).__name__}: {error}")
        report.feeds += 1
        pos += size
    for state in out:
        _check_state(report, state)
    report.accepted, report.rejected = len(out), Counter(decoder.rejected)
    got = [s.sequence for s in out]
    if got != expected:
        missing, extra = sorted(set(expected) - set(got)), sorted(set(got) - set(expected))
        report.violation("output", f"{len(missing)} intact frames lost (first {missing[:5]}), "
                                   f"{len(extra)} mutated frames let through (first {extra[:5]})")
    for reason, count in report.expected.items():
        got_count = decoder.rejected[reason]
        if got_count < count if reason in FRAMING else got_count != count:
            report.violation("counts", f"{reason}: {got_count} rejected, {count} expected")
    return report
