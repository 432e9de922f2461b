"""What every lock-step run records besides its task's own topics: the joint commands (the
command digest), the arms' state and C-IAC's record of the tick."""
from __future__ import annotations

from controller.ciac_assist import CiacAssistance
from controller.surgeme import Surgeme
from firmware_io.psm_bus import PsmNotReady
from harness.lockstep.rig import ARMS, Rig
from harness.recording import Recorder


def record_commands(recorder: Recorder, rig: Rig) -> None:
    """This tick's joint command of each arm that has one (what the command digest hashes)."""
    for arm, link in rig.controller.links.items():
        if link.command is not None:
            recorder.command(arm, link.command.q, link.command.jaw)


def record_arms(recorder: Recorder, rig: Rig, now: float) -> None:
    """Per arm: the true tool pose, true, measured and commanded joints, the supervisor's state."""
    for arm in ARMS:
        link = rig.controller.links[arm]
        recorder.message(f"/psm{arm}/tool_world_truth", now, {"T": rig.T_world_tip(arm)})
        recorder.message(f"/psm{arm}/true_js", now, {"position": rig.emulated_psms[arm].true_joint_positions()})
        try:
            js = link.psm.measured_js()
            recorder.message(f"/psm{arm}/measured_js", now, {"position": js.position, "jaw": js.jaw})
        except PsmNotReady:
            pass
        if link.command is not None:
            recorder.message(f"/psm{arm}/setpoint_js", now, {"position": link.command.q, "jaw": link.command.jaw})
        recorder.message(f"/psm{arm}/supervisor", now, {"state": link.supervisor.state.value})


def record_ciac(recorder: Recorder, now: float, assist: CiacAssistance | None) -> None:
    """C-IAC's record of the tick (lambda per axis, paradigm, throw), the paradigm also by name."""
    record = assist.record() if assist is not None else None
    if record:
        recorder.message("/ciac/psm1", now, {**record, "paradigm_label": Surgeme(record["paradigm"]).label})
