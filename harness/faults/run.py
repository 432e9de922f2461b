"""One fault run: the base scenario through its task's runner (`harness.task_kinds`), the fault injected, the wire
tapped, the reaction detected, the setpoints checked; the result is one matrix row.

`FaultSession` is the runner's tick hook: before the first tick it puts a `BusProbe` on
each arm's bus; around every tick it lets the injector act, drains the probes and asks
the detector. After the run the probes' setpoints are judged against the supervisors'
states by the unsafe-command checker, for both arms.
"""
from __future__ import annotations

import time
from collections.abc import Sequence

from firmware_io.sigma7 import Sigma7State
from harness.faults.bus import BusProbe
from harness.faults.checker import StateTimeline, check_commands, setpoint_moved_on
from harness.faults.detect import Detector
from harness.faults.injector_base import Injector
from harness.faults.kinds import build_injector
from harness.faults.master_faults import Sigma7WireFault
from harness.faults.matrix import FaultRow
from harness.faults.spec import FaultScenario
from harness.lockstep.rig import ARMS, Rig
from harness.lockstep.task import TickHook
from harness.task_kinds import task_kind

#: violations kept per row for the reader (all are counted)
SHOWN_VIOLATIONS = 5
#: controller events kept per row, from the onset on
SHOWN_EVENTS = 10
#: controller events that promise the last setpoint is kept on their tick
HOLDING_EVENTS = frozenset({"ik_failed", "refused"})


class FaultSession:
    """The tick hook of one fault run (see the module docstring)."""

    def __init__(self, fault: FaultScenario, injector: Injector) -> None:
        self.fault, self.injector = fault, injector
        self.detector = Detector(fault.expect, fault.fault.arm)
        self.probes: dict[int, BusProbe] = {}
        self.rig: Rig | None = None

    def before_tick(self, now: float, rig: Rig, hands: dict[int, Sigma7State]) -> None:
        if self.rig is None:
            self.rig = rig
            for arm, bus in zip(ARMS, rig.device_buses):
                self.probes[arm] = BusProbe(type(bus), bus.channel_id, arm)
            self.injector.probes = self.probes
        self.injector.before_tick(now, rig, hands)

    def after_tick(self, now: float, rig: Rig) -> None:
        self._observe(now, rig)
        extra = self.injector.after_tick(now, rig)
        if extra is not None:
            self._observe(extra, rig)

    def _observe(self, now: float, rig: Rig) -> None:
        for probe in self.probes.values():
            probe.drain(now)
        touched = self.injector.mutation.sequences if isinstance(self.injector, Sigma7WireFault) else None
        self.detector.update(now, rig, self.injector.onset, touched)

    def row(self, wall_time_s: float, period: float) -> FaultRow:
        fault, rig = self.fault, self.rig
        if rig is None:
            raise RuntimeError(f"fault run {fault.name} ended before its first tick")
        events = rig.controller.safety_events()
        violations, checked = [], 0
        for arm, probe in self.probes.items():
            timeline = StateTimeline((e.time, e.state.value) for e in events if e.arm == arm)
            violations += check_commands(probe.commands, timeline, period)
            checked += sum(c.kind == "setpoint" for c in probe.commands)
        detection = self.detector.detection
        problem = self.detector.problem
        if detection is not None and detection.by.event in HOLDING_EVENTS:
            problem = problem or setpoint_moved_on(self.probes[fault.fault.arm].commands, detection.time)
        onset = self.injector.onset
        if onset is None:
            problem = "the fault never took effect"
        return FaultRow(
            fault=fault.name, description=fault.description, kind=fault.fault.kind, arm=fault.fault.arm,
            injected_at=self.injector.onset, detected_at=None if detection is None else detection.time,
            bound=fault.expect.bound, expected=" or ".join(r.describe() for r in fault.expect.any_of),
            reaction="not detected" if detection is None else detection.reaction,
            final_state=rig.controller.state(fault.fault.arm).value, unsafe_commands=len(violations),
            setpoints_checked=checked,
            violations=[f"{v.time:.3f} s PSM{v.arm} {v.rule}: {v.detail}" for v in violations[:SHOWN_VIOLATIONS]],
            problem=problem, wall_time_s=wall_time_s, events_after=self._events_after(onset),
        )

    def _events_after(self, onset: float | None) -> list[str]:
        """What the controller said from the onset on (both arms), for the reader."""
        if onset is None or self.rig is None:
            return []
        controller = self.rig.controller
        said = [(e.time, f"PSM{e.arm} {e.state.value} ({e.kind}): {e.reason}") for e in controller.safety_events()]
        said += [(e.time, f"{'PSM' + str(e.arm) if e.arm else 'loop'} {e.kind}: {e.detail}") for e in controller.events]
        return [f"{t:.3f} s {text}" for t, text in sorted(said) if t >= onset][:SHOWN_EVENTS]


def run_fault(fault: FaultScenario, seed: int = 1, hooks: Sequence[TickHook] = ()) -> FaultRow:
    """Run one fault scenario and return its matrix row; `hooks` act before the fault's
    own (e.g. to try a variant of the controller against the same fault)."""
    injector = build_injector(fault.fault)
    scenario = injector.prepare(fault.base_scenario())
    session = FaultSession(fault, injector)
    wall = time.perf_counter()  # reported only, never used to decide anything
    try:
        task_kind(scenario.task.kind).run(scenario, seed, controller=fault.controller, hooks=[*hooks, session])
    finally:
        for probe in session.probes.values():
            probe.close()
    return session.row(time.perf_counter() - wall, scenario.period)
