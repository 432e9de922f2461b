"""100,000 mutated frames through PsmCodec.decode and, over a virtual bus, PsmClient.poll.

The fuzzer (harness/fuzzing/bus.py) judges every frame against a struct-only reference
decoder and the client's counters and measured_js against a model of its rules, so the
counts asserted here are exact, not "something was rejected".
"""
from __future__ import annotations

import can
import pytest

from firmware_io.psm_codec import PsmCodec
from harness.fuzzing.bus import FrameSource, run_bus_fuzz
from harness.fuzzing.bus_reference import reference_decode


@pytest.fixture(scope="module")
def report():
    return run_bus_fuzz(100_000, seed=0)  # one run shared by the tests below (about 5 s)


def test_100k_frames_decode_as_the_reference_says_with_no_exception_and_nothing_non_finite(report, capsys):
    with capsys.disabled():
        print(f"\n{report.summary()}")
    assert report.frames == 100_000 and report.frames - report.mutations["intact"] > 90_000
    assert report.violations["exception"] == 0
    assert report.violations["decode_mismatch"] == 0, report.examples
    assert report.violations["non_finite"] == 0 and report.violations["client_non_finite"] == 0
    for reason in ("unknown_id", "bad_length", "remote_frame", "bad_enum", "non_finite"):
        assert report.outcomes[reason] > 1000, reason  # every reject path really ran
    for kind in ("StateFrame", "HeartbeatFrame", "FaultFrame", "SetpointFrame", "CommandFrame", "ignored"):
        assert report.outcomes[kind] > 500, kind


def test_the_client_counts_every_reject_by_reason_and_every_error_frame(report):
    assert +report.violations == {}, report.examples
    decoded_rejects = {r: report.outcomes[r] for r in ("unknown_id", "bad_length", "remote_frame", "bad_enum",
                                                         "non_finite")}
    for reason, count in decoded_rejects.items():
        assert report.client_rejected[reason] == count, reason
    assert report.client_bus_errors == report.mutations["error_frame"] > 5000
    assert report.client_rejected["stale_sequence"] > 1000 and report.client_rejected["stale_heartbeat"] > 100
    unexpected = report.outcomes["SetpointFrame"] + report.outcomes["CommandFrame"]  # this arm's, sent by another node
    assert report.client_rejected["unexpected_frame"] == unexpected
    assert report.client_states > 5000


def test_after_a_boot_heartbeat_the_client_has_no_joint_state_until_a_new_one_arrives(report):
    """Found by this fuzz (7 of 100,000 frames' polls): PsmClient voided its STATE on BOOT but
    kept the cached measured_js, so a pre-boot joint state was still returned (fixed in cebce30)."""
    assert report.violations["client_measured_js_after_boot"] == 0, report.examples


def test_the_reference_agrees_with_the_codec_on_clean_frames_and_the_fuzzer_is_seeded():
    codec = PsmCodec(1)
    assert reference_decode(1, codec.state(7, [0.5] * 7, [0.25] * 7)) == ("StateFrame", 7, (0.5,) * 7, (0.25,) * 7)
    assert reference_decode(1, codec.heartbeat(3, "FAULT")) == ("HeartbeatFrame", 3, "FAULT")
    assert reference_decode(2, codec.state(7, [0.5] * 7, [0.25] * 7)) is None  # PSM1's frame on PSM2's decoder
    remote = can.Message(arbitration_id=codec.state_id, is_remote_frame=True, is_extended_id=False)
    assert reference_decode(1, remote) == codec.decode(remote) == "remote_frame"
    a, b = FrameSource(1, seed=5), FrameSource(1, seed=5)
    assert [(m, bytes(x.data), x.arbitration_id) for m, x in (a.draw() for _ in range(500))] == \
           [(m, bytes(x.data), x.arbitration_id) for m, x in (b.draw() for _ in range(500))]
