"""Did the controller notice? The first expected reaction after a fault's onset, and when.

Each tick the detector looks at what the controller itself exposes (its supervisors'
safety events, its events, the sigma.7 client's reject counters, C-IAC's lambda) and
keeps the first reaction of the fault file's `expect.any_of` that is new since the
onset: a state entered, an event emitted, a counter that grew, lambda come down. A
reaction already present before the onset does not count, and a lambda that was
already at its floor makes the row fail (the fault could not have been seen).
"""
from __future__ import annotations

from dataclasses import dataclass

from harness.faults.spec import Expectation, Reaction
from harness.lockstep.rig import Rig


@dataclass(frozen=True)
class Detection:
    time: float
    reaction: str  # what was seen, for the matrix
    by: Reaction  # which of the expected reactions it was


def _lambda(rig: Rig, arm: int) -> float | None:
    assist = rig.controller.assistance.get(arm)
    if assist is None:
        return None
    value = assist.record().get("lambda")
    return None if value is None else float(value)


class Detector:
    """Watches one arm for the reactions of `expect`."""

    def __init__(self, expect: Expectation, arm: int) -> None:
        self.expect, self.arm = expect, arm
        self.detection: Detection | None = None
        self.problem: str | None = None  # why the row cannot pass although something was seen
        self._baseline: dict[str, int] | None = None
        self._previous: dict[str, int] = {}
        self._previous_lambda: float | None = None
        self._lambda_at_onset: float | None = None  # as it was on the tick before the onset
        self._touched: list[int] = []

    def _counters(self, rig: Rig) -> dict[str, int]:
        decoder = rig.clients[self.arm].decoder
        return {**decoder.rejected, "_missed": decoder.missed, "_rejected": sum(decoder.rejected.values())}

    def update(self, now: float, rig: Rig, onset: float | None, touched: list[int] | None = None) -> None:
        """Called after every tick with the injector's onset so far (None: not yet)."""
        counters = self._counters(rig)
        if onset is None:
            self._previous, self._previous_lambda = counters, _lambda(rig, self.arm)
            return
        if self._baseline is None:  # the tick of the onset: compare with the tick before it
            self._baseline, self._lambda_at_onset = self._previous, self._previous_lambda
        self._touched = touched or []
        if self.detection is None:
            for reaction in self.expect.any_of:
                seen = self._seen(reaction, now, rig, onset, counters)
                if seen is not None:
                    self.detection = Detection(*seen, reaction)
                    break
        if self.detection is not None and any(r.intact for r in self.expect.any_of):
            grew = counters["_rejected"] - self._baseline.get("_rejected", 0)
            if grew:
                self.problem = f"{grew} frame(s) refused after the split/merge"

    def _seen(self, reaction: Reaction, now: float, rig: Rig, onset: float,
              counters: dict[str, int]) -> tuple[float, str] | None:
        controller = rig.controller
        if reaction.state is not None:
            for event in controller.safety_events():
                if event.arm == self.arm and event.time >= onset and event.state.value == reaction.state:
                    return event.time, f"{event.state.value}: {event.reason}"
            return None
        if reaction.event is not None:
            for event in controller.events:
                if event.arm in (self.arm, 0) and event.time >= onset and event.kind == reaction.event:
                    return event.time, f"{event.kind}: {event.detail}"
            return None
        if reaction.reject is not None:
            grew = counters.get(reaction.reject, 0) - self._baseline.get(reaction.reject, 0)
            return (now, f"rejected {reaction.reject} x{grew}") if grew > 0 else None
        if reaction.intact:
            latest = rig.clients[self.arm].latest
            if not self._touched or latest is None or latest.sequence < max(self._touched):
                return None
            lost = counters["_missed"] - self._baseline.get("_missed", 0)
            refused = counters["_rejected"] - self._baseline.get("_rejected", 0)
            if lost or refused:
                self.problem = f"{lost} frame(s) lost, {refused} refused"
            return now, f"{len(self._touched)} frame(s) decoded whole, {lost} lost, {refused} refused"
        value = _lambda(rig, self.arm)
        if value is None:
            self.problem = "no C-IAC lambda on this arm: run the fault with controller: ciac"
            return None
        before = self._lambda_at_onset
        if before is None or before <= reaction.lambda_at_most:
            self.problem = f"lambda was {before} at the onset, already at or below {reaction.lambda_at_most}"
            return None
        return (now, f"lambda {before:.2f} -> {value:.2f}") if value <= reaction.lambda_at_most else None
