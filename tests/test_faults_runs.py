"""Fault runs on the lock-step rig (a representative subset of the matrix), the fault
files themselves, and `ciac-harness faults` end to end on one fault."""
from __future__ import annotations

import json
from dataclasses import replace
from functools import cache

import pytest

from controller.rate_limit import RateLimiter
from harness.cli import main as cli_main
from harness.faults.kinds import build_injector
from harness.faults.matrix import FaultRow
from harness.faults.run import run_fault
from harness.faults.spec import FaultScenario, Reaction, load_faults

FAULTS = {f.name: f for f in load_faults()}


def test_every_fault_file_loads_names_its_base_and_builds_an_injector():
    assert len(FAULTS) >= 25
    for fault in FAULTS.values():
        build_injector(fault.fault)
        assert fault.base_scenario().time_limit == fault.duration
        assert fault.expect.why, f"{fault.name} states no reason for its bound"


def test_an_unknown_kind_is_a_clear_error():
    fault = FAULTS["sigma7-silent"].fault.model_copy(update={"kind": "gremlins"})
    with pytest.raises(ValueError, match="unknown fault kind 'gremlins'"):
        build_injector(fault)


def test_a_fault_after_the_run_ends_is_refused():
    data = FAULTS["sigma7-silent"].model_dump()
    data["fault"]["at"] = 5.0
    with pytest.raises(ValueError, match="does not happen within"):
        FaultScenario.model_validate(data)


def shortened(name: str, duration: float) -> FaultScenario:
    return FAULTS[name].model_copy(update={"duration": duration})


@cache
def run(name: str, duration: float) -> FaultRow:
    return run_fault(shortened(name, duration))


@pytest.mark.parametrize("name, duration, reaction, latency_ms", [
    ("sigma7-silent", 0.7, "HOLD: master stream silent", (28, 32)),
    ("sigma7-bad-crc", 0.55, "rejected bad_crc x1", (0, 1)),
    ("sigma7-split", 0.55, "1 frame(s) decoded whole, 0 lost, 0 refused", (0, 2)),
    ("psm-heartbeat-stopped", 0.75, "FAULT: PSM1 heartbeat missing", (90, 112)),
    ("can-error-frame", 0.55, "FAULT: PSM1 bus reported 1 error frame", (0, 1)),
    ("link-latency", 0.8, "lambda 0.22 -> 0.00", (148, 152)),
    ("suture-psm2-heartbeat-stopped", 1.2, "FAULT: PSM2 heartbeat missing", (90, 112)),  # composed with the suture
])
def test_fault_detected_within_its_bound_and_nothing_unsafe_on_the_wire(name, duration, reaction, latency_ms):
    row = run(name, duration)
    assert row.reaction.startswith(reaction)
    assert latency_ms[0] <= row.latency * 1e3 <= latency_ms[1]
    assert row.unsafe_commands == 0 and row.setpoints_checked > 500
    assert row.passed


def test_a_row_fails_against_a_bound_tighter_than_the_measured_latency_or_with_an_unsafe_command():
    row = run("sigma7-silent", 0.7)
    assert row.passed
    assert not replace(row, bound=row.latency - 0.001).passed
    assert not replace(row, unsafe_commands=1).passed


def test_after_a_fault_no_setpoint_reaches_the_psm_and_before_it_the_arm_moved():
    row = run_fault(shortened("psm-fault-frame", 0.6))
    assert row.final_state == "FAULT" and row.latency == 0.0
    assert row.unsafe_commands == 0 and row.passed


class NoRateLimit:
    """A controller variant without its velocity bound (limits a thousand times the dVRK's)."""

    def before_tick(self, now, rig, hands):
        for link in rig.controller.links.values():
            link.limiter = RateLimiter(limits=(1e3,) * 6, jaw_limit=1e3)

    def after_tick(self, now, rig):
        pass


def test_the_checker_catches_a_pose_jump_on_the_wire_when_the_controller_lets_it_through():
    guarded = run("master-pose-jump", 0.55)
    assert guarded.passed and guarded.unsafe_commands == 0 and guarded.reaction.startswith("rate_limited")
    unguarded = run_fault(shortened("master-pose-jump", 0.55), hooks=[NoRateLimit()])
    assert unguarded.unsafe_commands >= 1 and not unguarded.passed
    assert any(v.startswith("0.500 s PSM1 over_speed: joint 0") for v in unguarded.violations)


def test_a_fault_that_is_never_detected_fails_its_row():
    # a silent stream expected to trip FAULT: the supervisor holds instead, so no detection
    fault = shortened("sigma7-silent", 0.7)
    row = run_fault(fault.model_copy(update={"expect": fault.expect.model_copy(update={"any_of": [Reaction(state="FAULT")]})}))
    assert row.detected_at is None and row.reaction == "not detected" and not row.passed


def test_cli_writes_the_matrix(tmp_path, capsys):
    out = tmp_path / "faults.json"
    fault = shortened("sigma7-duplicate", 0.55)
    (tmp_path / "dup.yaml").write_text(json.dumps(fault.model_dump(mode="json")))  # JSON is YAML
    code = cli_main(["faults", "--dir", str(tmp_path), "--json", str(out)])
    data = json.loads(out.read_text())
    assert code == 0 and data["faults"] == 1 and data["passed"] == 1 and data["unsafe_commands"] == 0
    assert data["rows"][0]["reaction"] == "rejected duplicate_sequence x1" and data["rows"][0]["outcome"] == "pass"
    assert "Fault matrix" in capsys.readouterr().out
