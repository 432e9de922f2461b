"""sigma.7 wire mutations, fed straight to the link's StreamDecoder: each is refused (or
decoded whole) for the reason its fault scenario expects."""
from __future__ import annotations

import numpy as np
import pytest

from firmware_io.sigma7 import Buttons, Sigma7State, StreamDecoder, encode_state
from harness.faults import wire

PERIOD = 0.001


def state(i: int) -> bytes:
    sample = Sigma7State(position=[0.01 * i, 0.0, 0.0], rotation=np.eye(3), linear_velocity=np.zeros(3),
                         angular_velocity=np.zeros(3), gripper_angle=0.3, gripper_velocity=0.0,
                         buttons=Buttons.PRESENCE, sequence=i, timestamp=i * PERIOD)
    return encode_state(sample)


def stream(mutation: wire.FrameMutation, n: int = 40) -> tuple[StreamDecoder, list[list[Sigma7State]]]:
    """n frames through `mutation`, one a tick, pending bytes first as the WireTap does."""
    decoder: StreamDecoder = StreamDecoder()
    per_tick = []
    for i in range(1, n + 1):
        now = i * PERIOD
        data = b"".join(mutation.pending(now) + mutation(now, state(i)))
        per_tick.append(decoder.feed(data))
    return decoder, per_tick


@pytest.mark.parametrize("mutation, reason", [
    (wire.BadMagic(0.01), "bad_magic"),
    (wire.BadLength(0.01), "bad_length"),
    (wire.BadCrc(0.01), "bad_crc"),
    (wire.Duplicate(0.01), "duplicate_sequence"),
    (wire.Replay(0.02, age=0.01), "old_sequence"),
    (wire.Reorder(0.01), "old_sequence"),
    (wire.StaleTimestamp(0.01, age=0.005), "stale_timestamp"),
    (wire.NonFinite(0.01), "non_finite"),
    (wire.BadRotation(0.01), "bad_rotation"),
])
def test_each_damage_is_refused_for_its_reason_and_only_once(mutation, reason):
    decoder, _ = stream(mutation)
    assert decoder.rejected[reason] == 1
    assert sum(decoder.rejected.values()) == 1
    assert mutation.touched == 1 and mutation.first_at == pytest.approx(0.01 if not isinstance(mutation, wire.Replay) else 0.02)


def test_a_clean_stream_has_no_rejects():
    decoder, _ = stream(wire.BadCrc(1.0))  # never active
    assert decoder.accepted == 40 and not decoder.rejected


@pytest.mark.parametrize("mutation", [wire.Split(0.01, head=17), wire.Merge(0.01)])
def test_split_and_merged_frames_decode_whole(mutation):
    decoder, per_tick = stream(mutation)
    assert decoder.accepted == 40 and decoder.missed == 0 and not decoder.rejected
    assert per_tick[9] == []  # the tick of the damage: half a frame, or a frame held back
    assert [s.sequence for s in per_tick[10]] == [10, 11]  # the rest comes with the next frame


def test_silence_sends_nothing_for_its_window():
    decoder, per_tick = stream(wire.Silence(0.01, None, 0.02))
    assert [i + 1 for i, t in enumerate(per_tick) if not t] == list(range(10, 20))
    assert decoder.missed == 10


def test_the_jitter_queue_swings_the_delay_without_reordering():
    mutation = wire.QueueSwing(0.0, swing=0.004, period=0.01)
    decoder, per_tick = stream(mutation, n=60)
    assert not decoder.rejected and decoder.missed == 0
    delays = [(i + 1) * PERIOD - s.timestamp for i, t in enumerate(per_tick) if t for s in t[-1:]]
    assert max(delays) == pytest.approx(0.004, abs=PERIOD) and min(delays) <= PERIOD + 1e-9  # a tick's quantum


def test_a_rewrite_moves_the_reported_pose_and_keeps_the_frame_valid():
    mutation = wire.Rewrite(0.01, offset=lambda t: np.array([0.05, 0.0, 0.0]),
                            rotvec=lambda t: np.array([0.0, 0.0, 0.1]))
    decoder, per_tick = stream(mutation, n=12)
    assert not decoder.rejected
    moved = per_tick[10][0]
    assert moved.position[0] == pytest.approx(0.11 + 0.05)
    assert np.arctan2(moved.rotation[1, 0], moved.rotation[0, 0]) == pytest.approx(0.1)
