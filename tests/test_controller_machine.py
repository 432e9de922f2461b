"""The hypothesis state machine over the whole controller (harness/fuzzing/controller_machine.py).

CI runs 200 examples of up to 20 rules (about 15 s), half of them bimanual; `ciac-harness
fuzz controller --examples N` runs more. The machine judges the setpoints that really went
on the bus.
Below it, two supervisor faults the machine found (fixed in 210faf0), each on its own.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.controller import Controller
from controller.rate_limit import RateLimiter
from controller.safety import ArmSupervisor, SupervisorState
from controller.tracking import TrackingMonitor
from firmware_io.sigma7_frames import Buttons
from harness.fuzzing.controller_bed import ControllerBed
from harness.fuzzing.controller_machine import KEY, ControllerMachine, run_controller_fuzz
from harness.fuzzing.setpoint_judge import VELOCITY_BOUND
from harness.lockstep.rig import aim_joints

EXAMPLES, STEPS = 200, 20
ARM = 1


def test_no_falsified_invariant_in_200_runs_over_the_whole_controller(capsys):
    report = run_controller_fuzz(EXAMPLES, STEPS)
    with capsys.disabled():
        print(f"\n{report.summary()}")
    assert report.failures == [], "\n\n".join(report.failures)
    assert report.runs >= EXAMPLES and report.ticks > 25_000
    assert report.setpoints > 5000 and report.moving > 1000  # the arm really moved, and was judged
    for state in SupervisorState:
        assert report.states[state.value] > 50, state  # every supervisor state was visited
    rules = [name for name in dir(ControllerMachine)
             if getattr(getattr(ControllerMachine, name), "hypothesis_stateful_rule", None)]
    assert len(report.rules) >= len(rules) >= 20  # every rule ran (heartbeat_reports counts per state)
    assert 0.0 <= report.lam_min < report.lam_max <= 1.0  # C-IAC was attached and stepped


def _bed(key: bytes | None = None) -> tuple[ControllerBed, list]:
    bed = ControllerBed({ARM: aim_joints(np.array([0.0, 0.0, -0.12]))}, key=key)
    return bed, []


def _hand(bed: ControllerBed, now: float, x: float = 0.0) -> bytes:
    """A present hand at (x, 0, 0), aligned with the tool."""
    R = aligned_master_rotation(bed.links[ARM].mapping.R_psm_master,
                                kinematics.forward(np.array(bed.psms[ARM].position[:6])))
    values = [x, 0.0, 0.0, *R.ravel().tolist(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0]
    return bed.masters[ARM].state(now, values, int(Buttons.PRESENCE))


def _run(bed: ControllerBed, ticks: int, setpoints: list) -> None:
    for _ in range(ticks):
        setpoints += bed.tick(0.001, {ARM: _hand(bed, bed.clock.now() + 0.001)})[ARM]


@pytest.mark.parametrize("key", [None, KEY], ids=["plain", "authenticated"])
def test_the_bed_without_faults_engages_the_arm(key):
    """The bed itself: a clean run enables, homes, aligns and engages the arm."""
    bed, setpoints = _bed(key)
    try:
        _run(bed, 50, setpoints)
        assert bed.controller.state(ARM) is SupervisorState.ENABLED and len(setpoints) > 30
        assert bed.psms[ARM].commands[0][1] == "ENABLE" and bed.psms[ARM].state == "ENABLED"
        assert bed.links[ARM].master.authenticated == (key is not None)
        assert bed.links[ARM].master.decoder.accepted == 50
    finally:
        bed.close()


@pytest.mark.parametrize("cut", [1, 60, 185, 400])
def test_a_split_frame_reaches_the_decoder_in_two_reads_and_is_accepted(cut):
    """The machine's split_frame rule: the frame's head in one read, its tail in the next,
    in that order; the decoder accepts it whole and the judge dates the sample to the read
    that completed it (the first when the cut is past the frame's end)."""
    machine = ControllerMachine()
    machine.build(tip=(0.0, 0.0, 0.02), bimanual=False, authenticated=False, ciac=False, window=1)
    try:
        machine._run(5)
        decoder = machine.bed.links[ARM].master.decoder
        accepted, rejected, start = decoder.accepted, sum(decoder.rejected.values()), machine.bed.clock.now()
        machine.split_frame(arm=ARM, cut=cut)
        assert decoder.accepted == accepted + 1 and sum(decoder.rejected.values()) == rejected
        whole = cut >= len(machine.sent[ARM][-1])
        assert machine.judges[ARM].last_valid == pytest.approx(start + (0.001 if whole else 0.002))
    finally:
        machine.teardown()


def test_a_can_error_frame_read_on_the_first_tick_faults_the_arm():
    """Found by the machine: the supervisor took its first tick's bus-error count as the
    baseline, so an error frame read on that tick never faulted the arm, and it enabled
    and moved. Minimal example: one error frame on the bus before the first update."""
    bed, setpoints = _bed()
    try:
        bed.psms[ARM].error_frame(0x04)
        _run(bed, 60, setpoints)
        assert bed.links[ARM].psm.bus_errors == 1
        assert bed.controller.state(ARM) is SupervisorState.FAULT, [e.reason for e in bed.controller.safety_events()]
        assert setpoints == []
    finally:
        bed.close()


def test_a_fault_frame_while_disabled_faults_the_arm_until_reset():
    """Found by the machine: safety.py's table said a PSM FAULT frame faults the arm in any
    state but FAULT, but `_fault_reason` skipped it while DISABLED. The PSM faults in the
    window between ENABLE and its ENABLED heartbeat, then power-cycles; the controller's
    next ENABLE cleared the client's fault and the arm moved with nobody having reset it."""
    bed, setpoints = _bed()
    try:
        _run(bed, 1, setpoints)  # the controller sends ENABLE; the PSM enables, its heartbeat is due in 10 ms
        bed.psms[ARM].fault("POWER")
        _run(bed, 5, setpoints)
        bed.psms[ARM].reboot(bed.clock.now())
        _run(bed, 200, setpoints)
        assert bed.controller.state(ARM) is SupervisorState.FAULT, [e.reason for e in bed.controller.safety_events()]
        assert setpoints == []
    finally:
        bed.close()


@pytest.mark.parametrize("period", [0.05, 2.0])
def test_a_stalled_loop_does_not_license_a_jump(period):
    """A clock step of `period` s between two updates, with the hand jumping 0.2 m meanwhile:
    the next setpoint moves no joint further than two nominal periods allow."""
    bed, setpoints = _bed()
    try:
        _run(bed, 50, setpoints)
        before = setpoints[-1].position
        after = bed.tick(period, {ARM: _hand(bed, bed.clock.now() + period, x=0.2)})[ARM]
        steps = np.abs(np.subtract(after[0].position, before))
        bound = np.array(VELOCITY_BOUND) * 0.002 + 1e-6
        assert np.all(steps <= bound) and steps.max() > 0.0, steps
    finally:
        bed.close()


def _no_rate_limit(monkeypatch):
    monkeypatch.setattr(RateLimiter, "limit", lambda self, previous, wanted, period: (wanted, None))


def _hold_in_fault(monkeypatch):
    monkeypatch.setattr(Controller, "_stop", lambda self, link: self._hold(link) if link.command is not None else None)


def _no_tracking_check(monkeypatch):
    monkeypatch.setattr(TrackingMonitor, "check", lambda self, now, setpoint, measured: None)


def _no_master_watchdog(monkeypatch):
    init = ArmSupervisor.__init__

    def without_watchdog(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self.watchdog = math.inf

    monkeypatch.setattr(ArmSupervisor, "__init__", without_watchdog)


@pytest.mark.parametrize("sabotage, found", [(_no_rate_limit, "stepped"), (_hold_in_fault, "a setpoint in FAULT"),
                                             (_no_tracking_check, "off its setpoint"),
                                             pytest.param(_no_master_watchdog, "motion on a master sample",
                                                          marks=pytest.mark.slow)],  # about 100 runs to find
                         ids=["no rate limit", "setpoints in FAULT", "no tracking check", "no master watchdog"])
def test_the_machine_catches_a_controller_that_breaks_its_contract(monkeypatch, sabotage, found):
    sabotage(monkeypatch)
    report = run_controller_fuzz(150, STEPS)  # stops at the first failure
    assert report.failures and found in report.failures[0], report.failures
