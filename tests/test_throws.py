"""ThrowSequence: debouncing, the boundaries where j advances, done, and the button."""
from __future__ import annotations

import math

import pytest

from controller.surgeme import Surgeme
from controller.throws import NOT_STARTED, ThrowSequence

P, PU, PL, H, O = Surgeme.POSITIONING, Surgeme.PUSH, Surgeme.PULL, Surgeme.HAND_OFF, Surgeme.OTHER
DT = 0.001


def feed(seq: ThrowSequence, t: float, surgeme: Surgeme | None, seconds: float) -> float:
    """Hold one raw reading for `seconds` at 1 kHz; return the time reached."""
    for _ in range(round(seconds / DT)):
        t += DT
        seq.update(t, surgeme)
    return t


def test_four_throws_with_thread_pulling_after_the_first_pulls() -> None:
    seq = ThrowSequence(4, dwell=0.1)
    t, js = 0.0, []
    for throw in range(4):
        for s in (P, PU, PL, O, H) if throw < 2 else (P, PU, PL, H):  # the paper: Other follows Pull
            t = feed(seq, t, s, 0.5)
            js.append(seq.j)
        assert seq.stage == H and seq.j == throw + 1  # complete only once the next Positioning shows
    assert js == [1] * 5 + [2] * 5 + [3] * 4 + [4] * 4
    t = feed(seq, t, O, 0.5)  # the last hand-off ends into Other: the suture is done
    assert seq.done and seq.paradigm == O


def test_an_early_hand_off_into_other_inside_a_throw_does_not_complete_it() -> None:
    seq = ThrowSequence(4, dwell=0.1)
    t = 0.0
    for s in (P, PU, PL, H, O, H):  # Hand-off misread during Pull, then the thread pulling, then the hand-off
        t = feed(seq, t, s, 0.5)
    assert seq.j == 1 and seq.stage == H and not seq.done
    t = feed(seq, t, P, 0.5)
    assert seq.j == 2 and seq.stage == P


def test_missed_hand_off_does_not_stall_and_positioning_starts_the_next_throw() -> None:
    seq = ThrowSequence(3, dwell=0.05)
    t = 0.0
    for s in (P, PU, PL):
        t = feed(seq, t, s, 0.2)
    assert seq.j == 1 and seq.stage == PL
    t = feed(seq, t, P, 0.2)
    assert seq.j == 2 and seq.stage == P and seq.paradigm == P


def test_flicker_shorter_than_the_dwell_changes_nothing() -> None:
    seq = ThrowSequence(4, dwell=0.1)
    t = 0.0
    for s in (P, PU, PL, H):
        t = feed(seq, t, s, 0.3)
    for _ in range(20):  # 50 ms bursts of Positioning and Other inside Hand-off
        t = feed(seq, t, P, 0.05)
        t = feed(seq, t, H, 0.05)
        t = feed(seq, t, O, 0.05)
        t = feed(seq, t, H, 0.05)
    assert seq.j == 1 and seq.confirmed == H and seq.stage == H


def test_a_reading_counts_exactly_after_the_dwell() -> None:
    seq = ThrowSequence(2, dwell=0.1)
    seq.update(1.0, PU)
    assert seq.update(1.0999, PU) is None
    assert seq.update(1.1, PU) == PU


def test_undecided_readings_keep_the_last_surgeme() -> None:
    seq = ThrowSequence(2, dwell=0.05)
    t = feed(seq, 0.0, PU, 0.1)
    t = feed(seq, t, None, 1.0)
    assert seq.confirmed == PU and seq.paradigm == PU
    assert ThrowSequence(2, 0.0).paradigm == O  # nothing confirmed yet: no constraint


def test_going_back_never_lowers_the_stage_or_j() -> None:
    seq = ThrowSequence(2, dwell=0.0)
    trace = []
    for k, s in enumerate((P, PU, PL, PU, P, PU, H, PL, O, H, O)):
        seq.update(k * 1.0, s)
        trace.append((seq.j, seq.stage, seq.done))
    assert trace == [
        (1, P, False), (1, PU, False), (1, PL, False), (1, PL, False),  # back to Push: stage stays
        (2, P, False), (2, PU, False), (2, H, False), (2, H, False),  # Positioning after Pull: throw 2
        (2, H, False),  # Other after a Pull is not the end of a hand-off
        (2, H, False), (2, NOT_STARTED, True),  # Hand-off into Other after the last throw: done
    ]


def test_button_advances_and_j_stops_at_n() -> None:
    seq = ThrowSequence(4, dwell=0.0)
    seq.update(0.0, PU)  # target reaching: Push throughout, the experimenter's button advances
    for expected in (2, 3, 4):
        seq.advance()
        assert seq.j == expected and not seq.done
    seq.advance()
    seq.advance()
    assert seq.j == 4 and seq.done and seq.paradigm == O


def test_time_and_arguments_are_checked() -> None:
    seq = ThrowSequence(2, dwell=0.1)
    seq.update(1.0, P)
    with pytest.raises(ValueError, match="backwards"):
        seq.update(0.5, P)
    with pytest.raises(ValueError, match="finite"):
        seq.update(math.nan, P)
    with pytest.raises(ValueError, match="n_throws"):
        ThrowSequence(0, 0.1)
    with pytest.raises(ValueError, match="dwell"):
        ThrowSequence(2, -1.0)
