"""The throw sequence: which entry point j the paradigms aim at, from the surgemes seen.

A suture of N throws runs, per throw, Positioning -> Push -> Pull -> Hand-off (often with
Other in between: thread pulling, regrasping). The online classifier flickers (the paper
reports 65.5 % online accuracy), so a raw surgeme counts only after it has persisted for
`dwell` seconds: that debounced surgeme is `confirmed`, and it is the one the paradigm
follows. An undecided reading (None) breaks a run but never becomes confirmed: the last
confirmed surgeme stays.

Each throw keeps the furthest stage it has reached (Positioning < Push < Pull < Hand-off;
skipping a stage the classifier missed is allowed, going back never lowers it). Throw j is
complete, and j advances to j + 1, when a confirmed Positioning begins after throw j
reached Pull (a missed Hand-off does not stall the sequence). Other inside a throw changes
nothing: the paper sees thread pulling as Other following Pull in the first throws, before
the hand-off, so a Hand-off read early, during Pull or the thread pulling, and followed by
Other must not complete the throw (it did, in a simulated novice's C-IAC suture, and the
paradigms then aimed one entry point ahead for the rest of the run). Only after the last
throw does a Hand-off ending into Other finish the suture: there is no Positioning to come.

Pull and Hand-off of throw j already aim at x_{j+1} (see paradigms), so j is still the
current throw during them. When throw N completes, the sequence is `done`: from then on
the paradigm is Other (no constraint). `advance()` completes the current throw on an
outside event (the experimenter's button in the target-reaching study). j starts at 1,
never decreases and never exceeds N.
"""
from __future__ import annotations

import math

from controller.surgeme import Surgeme

#: No stage of the current throw seen yet.
NOT_STARTED = -1


class ThrowSequence:
    """Debounced surgeme, throw index j (1..N) and progress through the current throw."""

    def __init__(self, n_throws: int, dwell: float) -> None:
        if not (isinstance(n_throws, int) and not isinstance(n_throws, bool) and n_throws >= 1):
            raise ValueError(f"n_throws must be an integer >= 1, got {n_throws!r}")
        if not (math.isfinite(dwell) and dwell >= 0):
            raise ValueError(f"dwell must be a finite time >= 0 s, got {dwell!r}")
        self.n_throws = n_throws
        self.dwell = float(dwell)
        self.reset()

    def reset(self) -> None:
        """Back to throw 1, nothing confirmed."""
        self.j = 1
        self.stage = NOT_STARTED
        self.done = False
        self.confirmed: Surgeme | None = None
        self._candidate: Surgeme | None = None
        self._since = -math.inf
        self._last_now = -math.inf

    def update(self, now: float, surgeme: Surgeme | None) -> Surgeme | None:
        """Take the raw surgeme at `now` (s, non-decreasing); return the confirmed one."""
        if not math.isfinite(now):
            raise ValueError(f"now must be a finite time in s, got {now!r}")
        if now < self._last_now:
            raise ValueError(f"time went backwards: {now!r} after {self._last_now!r}")
        if surgeme is not None and type(surgeme) is not Surgeme:
            surgeme = Surgeme(surgeme)
        self._last_now = now
        if surgeme != self._candidate:
            self._candidate, self._since = surgeme, now
        if surgeme is not None and surgeme != self.confirmed and now - self._since >= self.dwell:
            self._confirm(surgeme)
        return self.confirmed

    def _confirm(self, new: Surgeme) -> None:
        old, self.confirmed = self.confirmed, new
        if self.done:
            return
        after_pull = new == Surgeme.POSITIONING and self.stage >= Surgeme.PULL
        last_handoff_over = (self.j == self.n_throws and old == Surgeme.HAND_OFF and new == Surgeme.OTHER
                             and self.stage == Surgeme.HAND_OFF)
        if after_pull or last_handoff_over:
            self.advance()
        if new != Surgeme.OTHER and not self.done:
            self.stage = max(self.stage, int(new))

    def advance(self) -> None:
        """Complete the current throw: the next one begins, or the sequence is done after N."""
        if self.done:
            return
        if self.j == self.n_throws:
            self.done = True
        else:
            self.j += 1
        self.stage = NOT_STARTED

    @property
    def paradigm(self) -> Surgeme:
        """The paradigm to apply: the confirmed surgeme, Other while none is or once done."""
        if self.done or self.confirmed is None:
            return Surgeme.OTHER
        return self.confirmed
