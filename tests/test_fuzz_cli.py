"""`ciac-harness fuzz ...` prints its counts, and the field-level sigma.7 fuzzer holds.

The sigma.7 fuzzer here (harness/fuzzing/sigma7.py) is independent of
tests/test_sigma7_fuzz.py: it re-seals each mutated field with a valid CRC (and tag), so
the decoder must reject on the field itself, and the counts are known in advance.
"""
from __future__ import annotations

import pytest

from harness.cli import main
from harness.fuzzing.sigma7 import FRAMING, run_sigma7_fuzz


@pytest.mark.parametrize("key", [None, bytes(range(32))], ids=["plain", "authenticated"])
def test_field_mutations_are_rejected_for_their_field_and_only_intact_frames_come_out(key, capsys):
    report = run_sigma7_fuzz(30_000, seed=3, key=key)
    with capsys.disabled():
        print(f"\n{report.summary()}")
    assert report.ok, report.examples
    assert report.accepted == report.mutations["intact"] > 1500
    for reason, count in report.expected.items():
        assert count > 1000, reason
        if reason not in FRAMING:
            assert report.rejected[reason] == count, reason
    assert (report.rejected["bad_tag"] > 1000) == (key is not None)
    assert report.mutations["garbage"] > 1000 and report.rejected["bad_magic"] > 500
    assert report.mutations["bit_flip"] > 1000 and report.mutations["truncate"] > 1000


def test_cli_runs_the_frame_fuzzers_and_prints_their_counts(capsys):
    assert main(["fuzz", "sigma7", "--frames", "3000", "--seed", "1"]) == 0
    assert main(["fuzz", "bus", "--frames", "3000", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "sigma7 plain: 3000 frames" in out and "sigma7 authenticated: 3000 frames" in out
    assert "bus PSM1: 3000 frames" in out and "bus PSM2: 3000 frames" in out and "client rejected: " in out and "bad_length" in out
    assert "violations: none" in out
