"""A run's safety transitions and controller events: all of them at the end (`run_events`),
and each on `/events` as it happens (`EventLog`)."""
from __future__ import annotations

from controller.controller import ControllerEvent
from controller.safety import SafetyEvent
from harness.foxglove_channels import log_message
from harness.lockstep.rig import Rig
from harness.recording import Recorder


def _safety_event(e: SafetyEvent) -> dict:
    return {"time": e.time, "arm": e.arm, "kind": "safety", "detail": f"{e.state.value}: {e.reason}"}


def _controller_event(e: ControllerEvent) -> dict:
    return {"time": e.time, "arm": e.arm, "kind": e.kind, "detail": e.detail}


def run_events(rig: Rig) -> list[dict]:
    """Every safety transition and controller event of the run so far, in time order."""
    return sorted([_safety_event(e) for e in rig.controller.safety_events()]
                  + [_controller_event(e) for e in rig.controller.events], key=lambda e: e["time"])


class EventLog:
    """A run's `/events` (and each as a Foxglove `Log` on `/log`), recorded as they happen
    rather than after the loop, so a killed run keeps every event up to the recorder's last
    flushed chunk.

    `after_tick` records the supervisors' and the controller's events that are new since
    the tick before, in the order `run_events` gives them; `mark` records the run's own
    (run_start, run_end; arm None)."""

    def __init__(self, rig: Rig, recorder: Recorder) -> None:
        self._controller = rig.controller
        self._recorder = recorder
        self._seen_controller = 0
        self._seen_safety = dict.fromkeys(rig.controller.links, 0)

    def mark(self, now: float, kind: str, detail: str) -> None:
        self._record({"time": now, "arm": None, "kind": kind, "detail": detail})

    def _record(self, event: dict) -> None:
        self._recorder.message("/events", event["time"], event)
        self._recorder.foxglove("/log", event["time"], log_message(event))

    def after_tick(self) -> None:
        new = []
        for arm, link in self._controller.links.items():
            events = link.supervisor.events
            if len(events) > self._seen_safety[arm]:
                new += [_safety_event(e) for e in events[self._seen_safety[arm]:]]
                self._seen_safety[arm] = len(events)
        events = self._controller.events
        if len(events) > self._seen_controller:
            new += [_controller_event(e) for e in events[self._seen_controller:]]
            self._seen_controller = len(events)
        for event in sorted(new, key=lambda e: e["time"]):
            self._record(event)
