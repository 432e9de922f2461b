"""Seeded fuzzing of StreamDecoder: over 100,000 mutated and truncated frames, batched.

Besides "no exception, nothing non-finite", the test knows which frames survived intact,
so it checks that exactly those (and only in sequence order) come out: a decoder that
dropped good frames or let a corrupted one through would fail here.
"""
from __future__ import annotations

import math
import random
from collections import Counter

import numpy as np
from scipy.spatial.transform import Rotation
from sigma7_samples import assert_sane_state

from firmware_io.sigma7 import MAX_FRAME, FrameType, StreamDecoder, encode_frame
from firmware_io.sigma7_frames import FORCE_PAYLOAD, STATE_PAYLOAD
from firmware_io.sigma7_limits import FORCE_REASONS, MAX_FORCE, MAX_GRIPPER_FORCE, MAX_TORQUE, force_violation

N_FRAMES = 115_000  # one in eight stays intact: over 100,000 are mutated
MUTATIONS = ("intact", "bit_flip", "truncate", "insert", "duplicate", "replay", "non_finite",
             "bad_rotation")


def _mutate(rng: random.Random, frame: bytes, kind: str) -> bytes:
    data = bytearray(frame)
    if kind == "bit_flip":
        for i in rng.sample(range(len(data) * 8), rng.randint(1, 3)):  # CRC-32 catches <= 3 bits
            data[i // 8] ^= 1 << (i % 8)
    elif kind == "truncate":
        del data[rng.randrange(1, len(data)):]
    elif kind == "insert":
        at = rng.randrange(1, len(data))
        data[at:at] = rng.randbytes(rng.randint(1, 40))
    return bytes(data)


def _payloads(seed: int, kinds: list[str]) -> list[bytes]:
    """STATE payloads, valid except for the frames whose kind says otherwise (built in bulk)."""
    rng = np.random.default_rng(seed)
    n = len(kinds)
    values = rng.uniform(-1.0, 1.0, (n, 20))
    values[:, 3:12] = Rotation.random(500, random_state=seed).as_matrix().reshape(500, 9)[
        rng.integers(500, size=n)]
    rows = np.arange(n)
    bad = rows[np.array(kinds) == "non_finite"]
    values[bad, rng.integers(20, size=len(bad))] = rng.choice([np.nan, np.inf, -np.inf], len(bad))
    bent = rows[np.array(kinds) == "bad_rotation"]
    values[bent, 3 + rng.integers(9, size=len(bent))] += rng.choice([1e-5, 0.1, -2.0], len(bent))
    buttons = rng.integers(16, size=n).tolist()
    return [STATE_PAYLOAD.pack(*row, b) for row, b in zip(values.tolist(), buttons)]


def _fuzz_stream(seed: int) -> tuple[bytes, list[int], dict[str, int]]:
    """The mutated byte stream, the sequences that must come out, and semantic reject counts."""
    rng = random.Random(seed)
    kinds = [rng.choice(MUTATIONS) for _ in range(N_FRAMES)]
    kinds[0] = "intact"  # duplicate and replay need an earlier intact frame
    payloads = _payloads(seed, kinds)
    chunks: list[bytes] = []
    intact: list[bytes] = []
    expected: list[int] = []
    semantic = {"duplicate_sequence": 0, "old_sequence": 0, "non_finite": 0, "bad_rotation": 0}
    for seq, (kind, payload) in enumerate(zip(kinds, payloads), start=1):
        if kind in ("duplicate", "replay"):
            chunks.append(intact[-1] if kind == "duplicate" else rng.choice(intact[-50:]))
            semantic["duplicate_sequence" if chunks[-1] is intact[-1] else "old_sequence"] += 1
            continue
        frame = encode_frame(FrameType.STATE, seq, seq * 1e-3, payload)
        chunks.append(_mutate(rng, frame, kind))
        if kind == "intact":
            intact.append(frame)
            expected.append(seq)
        elif kind in semantic:
            semantic[kind] += 1
    return b"".join(chunks), expected, semantic


def _feed_in_random_chunks(decoder: StreamDecoder, data: bytes, seed: int) -> list:
    rng, out, pos = random.Random(seed), [], 0
    while pos < len(data):
        size = rng.randint(1, 8192)
        out += decoder.feed(data[pos:pos + size])
        pos += size
    return out


def test_100k_mutated_frames_yield_exactly_the_intact_ones():
    data, expected, semantic = _fuzz_stream(seed=2024)
    assert N_FRAMES - len(expected) >= 100_000
    decoder = StreamDecoder()
    out = _feed_in_random_chunks(decoder, data, seed=1)
    for state in out:
        assert_sane_state(state)
    assert [s.sequence for s in out] == expected
    assert decoder.accepted == len(expected) > N_FRAMES // 10
    for reason, count in semantic.items():
        assert decoder.rejected[reason] == count, reason
    assert decoder.rejected["bad_crc"] > N_FRAMES // 10
    assert decoder.buffered < MAX_FRAME


#: per FORCE value, the largest fuzz draw: vectors' norms and the gripper force reach a quarter
#: past their sigma.7 bounds, so a fair share of the intact frames is out of range
_FORCE_SCALE = (*[0.75 * MAX_FORCE] * 3, *[0.75 * MAX_TORQUE] * 3, 1.25 * MAX_GRIPPER_FORCE)


def test_mutated_force_frames_never_yield_non_finite_or_out_of_range_values():
    rng = random.Random(7)
    chunks, out_of_range = [], Counter()
    for seq in range(1, 20_001):
        values = [rng.choice([rng.uniform(-s, s), math.nan, math.inf]) if rng.random() < 0.1
                  else rng.uniform(-s, s) for s in _FORCE_SCALE]
        frame = encode_frame(FrameType.FORCE, seq, seq * 1e-3, FORCE_PAYLOAD.pack(*values))
        kind = rng.choice(("intact", "bit_flip", "truncate", "insert"))
        chunks.append(_mutate(rng, frame, kind))
        if kind == "intact" and all(map(math.isfinite, values)) and force_violation(values):
            out_of_range[force_violation(values)[0]] += 1
    decoder = StreamDecoder(FrameType.FORCE)
    out = _feed_in_random_chunks(decoder, b"".join(chunks), seed=2)
    assert len(out) > 1000 and decoder.rejected["non_finite"] > 100
    for reason in FORCE_REASONS:  # every intact out-of-range frame counted under its reason
        assert decoder.rejected[reason] == out_of_range[reason] > 100, reason
    for cmd in out:
        assert np.isfinite(cmd.force).all() and np.isfinite(cmd.torque).all()
        assert math.isfinite(cmd.gripper_force) and math.isfinite(cmd.timestamp)
        assert force_violation([*cmd.force, *cmd.torque, cmd.gripper_force]) is None
    assert [c.sequence for c in out] == sorted({c.sequence for c in out})
