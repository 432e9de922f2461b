"""CiacBlender per tick: the Push promise, smooth switches, throws, degraded inputs, orientation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controller.ciac import CiacBlender, CiacConfig
from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.paradigms import needle_plane_error
from controller.surgeme import Surgeme

DT = 0.001
BASE = dict(
    entry_points=((0.015, 0.0, 0.0), (0.030, 0.0, 0.0), (0.045, 0.0, 0.0), (0.060, 0.0, 0.0)),
    workspace_lo=(-0.03, -0.04, -0.005),
    workspace_hi=(0.09, 0.04, 0.06),
    positioning_height=0.004,
    handoff_height=0.015,
    pull_height=0.02,
    intent_backend="scalar",
)
Z = np.zeros(3)


def config(**kw) -> CiacConfig:
    return CiacConfig(**{**BASE, **kw})


class Rig:
    """A blender driven at 1 kHz with a PSM that reaches its target within the tick."""

    def __init__(self, blender: CiacBlender, start: np.ndarray) -> None:
        self.blender, self.t, self.tool = blender, 0.0, np.array(start, dtype=float)
        blender.reset(0.0, self.tool)

    def run(self, seconds: float, x_cmd: np.ndarray, surgeme: Surgeme | None, **kw) -> list:
        outs = []
        for _ in range(round(seconds / DT)):
            self.t += DT
            out = self.blender.step(self.t, x_cmd, Z, self.tool, surgeme, **kw)
            self.tool = out.target
            outs.append(out)
        return outs


@pytest.mark.parametrize("d", [0.003, -0.002])
def test_push_deviation_from_the_entry_point_is_one_minus_lambda_of_the_drift(d: float) -> None:
    rig = Rig(CiacBlender(config(), LinearRampConfidence(1.0)), np.array([0.015, 0.0, 0.003]))
    x_cmd = np.array([0.015 + d, 0.004, 0.003])  # the operator drifts along the wound by d
    out = rig.run(2.0, x_cmd, Surgeme.PUSH)[-1]
    assert out.record["lambda_axis"] == [0.8, 0.0, 0.0]
    assert out.target[0] - 0.015 == pytest.approx(0.2 * d, abs=1e-12)
    assert out.target[1:] == pytest.approx(x_cmd[1:], abs=1e-12)  # free axes follow the operator


def test_push_promise_holds_for_a_beta_confidence_too() -> None:
    conf = BetaConfidence(window=30, w1=1.0, w0=1.0, alpha0=1.0, beta0=1.0)
    rig = Rig(CiacBlender(config(), conf), np.array([0.030, 0.0, 0.003]))
    rig.blender.throws.advance()  # aim at entry point 2
    x_cmd = np.array([0.034, 0.0, 0.003])
    for k in range(60):  # 2 s of frames at 30 Hz, keydot seen in 2 of every 3
        rig.run(DT, x_cmd, Surgeme.PUSH, vision=(k % 3 != 0, False))
        out = rig.run(1 / 30 - DT, x_cmd, Surgeme.PUSH)[-1]
    lam = conf.value
    assert 0.0 < lam < 0.8 and out.record["lambda_axis"][0] == lam
    assert out.target[0] - 0.030 == pytest.approx((1 - lam) * 0.004, abs=1e-12)


def _largest_step(blender: CiacBlender) -> float:
    rig = Rig(blender, np.array([0.02, 0.01, 0.01]))
    x_cmd = np.array([0.022, 0.012, 0.012])
    targets = [out.target for s in (Surgeme.POSITIONING, Surgeme.PUSH, Surgeme.PULL, Surgeme.HAND_OFF, Surgeme.OTHER)
               for out in rig.run(1.5, x_cmd, s)]
    return float(np.abs(np.diff(np.array(targets), axis=0)).max())


def test_a_handed_back_axis_does_not_move_and_the_bare_blend_would() -> None:
    targets = {}
    for reindex in (True, False):
        rig = Rig(CiacBlender(config(reindex_on_handback=reindex), LinearRampConfidence(0.01)), np.array([0.016, 0.0, 0.004]))
        x_cmd = np.array([0.016, 0.0, 0.010])  # the operator's hand 6 mm above the held height
        before = rig.run(2.0, x_cmd, Surgeme.POSITIONING)[-1].target[2]
        targets[reindex] = (before, [out.target[2] for out in rig.run(1.0, x_cmd, Surgeme.PUSH)])
    before, push = targets[True]
    assert max(abs(z - before) for z in push) < 1e-12
    before, push = targets[False]
    assert before == pytest.approx(0.8 * 0.004 + 0.2 * 0.010, abs=1e-9) and push[-1] == pytest.approx(0.010, abs=1e-9)


def test_paradigm_switches_never_make_the_target_jump() -> None:
    smooth = _largest_step(CiacBlender(config(), LinearRampConfidence(0.01)))
    abrupt = _largest_step(CiacBlender(config(mask_slew=0.0, robot_speed=1e3), LinearRampConfidence(0.01)))
    assert smooth < 2.5e-4  # 0.8 * 1 ms / 0.25 s * (< 0.05 m) + 0.05 m/s * 1 ms
    assert abrupt > 5e-3  # the paper's bare blend would jump by lambda * (tau_r - tau_h)


def test_a_whole_throw_aims_at_the_next_entry_point_and_advances_j() -> None:
    rig = Rig(CiacBlender(config(dwell=0.1), LinearRampConfidence(0.01, lam_max=1.0)), np.array([0.01, 0.0, 0.01]))
    x_cmd = np.array([0.016, 0.002, 0.008])
    pos = rig.run(2.0, x_cmd, Surgeme.POSITIONING)[-1]
    assert pos.target == pytest.approx([0.016, 0.002, 0.004], abs=1e-9)  # fixed height, lambda_z = 1
    push = rig.run(2.0, x_cmd, Surgeme.PUSH)[-1]
    # z is handed back where Positioning held it (re-indexed), not at the operator's 8 mm
    assert push.target == pytest.approx([0.015, 0.002, 0.004], abs=1e-9)
    push = rig.run(1.0, x_cmd - [0.0, 0.0, 0.001], Surgeme.PUSH)[-1]
    assert push.target[2] == pytest.approx(0.003, abs=1e-9)  # and the operator's motion moves it 1:1
    pull = rig.run(2.0, x_cmd, Surgeme.PULL)[-1]
    assert pull.record["j"] == 1 and pull.target[0] == pytest.approx(0.030, abs=1e-9)
    assert pull.target[2] == pytest.approx(0.02, abs=1e-9)  # held above the tissue at the pull height
    hand = rig.run(2.0, x_cmd, Surgeme.HAND_OFF)[-1]
    assert hand.target == pytest.approx([0.030, 0.002, 0.015], abs=1e-9)
    other = rig.run(0.5, x_cmd, Surgeme.OTHER)[-1]
    assert other.record["j"] == 1 and other.record["paradigm"] == Surgeme.OTHER  # Other inside a throw
    nxt = rig.run(0.5, x_cmd, Surgeme.POSITIONING)[-1]
    assert nxt.record["j"] == 2 and nxt.record["stage"] == int(Surgeme.POSITIONING)


def test_non_finite_inputs_fall_back_to_the_operator_and_are_flagged() -> None:
    rig = Rig(CiacBlender(config(), LinearRampConfidence(0.01)), np.array([0.015, 0.0, 0.003]))
    x_cmd = np.array([0.02, 0.0, 0.003])
    rig.run(1.0, x_cmd, Surgeme.PUSH)
    out = rig.blender.step(rig.t + DT, x_cmd, Z, np.array([math.nan, 0.0, 0.0]), Surgeme.PUSH)
    assert out.record["flags"] == ["camera_timeout", "nonfinite_input"] and np.array_equal(out.target, x_cmd)
    held = rig.blender.step(rig.t + 2 * DT, np.array([math.inf, 0, 0]), Z, x_cmd, Surgeme.PUSH)
    assert np.array_equal(held.target, x_cmd)  # no finite command either: hold
    bad_force = rig.blender.step(rig.t + 3 * DT, x_cmd, Z, x_cmd, Surgeme.PUSH, u_h=np.array([0, math.nan, 0]))
    assert "nonfinite_input" in bad_force.record["flags"] and np.all(np.isfinite(bad_force.target))


def test_clutch_and_link_loss_hold_the_target_and_restart_the_filter() -> None:
    rig = Rig(CiacBlender(config(), LinearRampConfidence(0.01)), np.array([0.015, 0.0, 0.003]))
    rig.run(1.0, np.array([0.02, 0.0, 0.003]), Surgeme.PUSH)
    before = rig.tool.copy()
    for flag, kw in (("clutch", {"clutch": True}), ("link_lost", {"link_ok": False})):
        outs = rig.run(0.2, np.array([0.05, 0.03, 0.02]), Surgeme.PUSH, **kw)
        assert all(np.array_equal(o.target, before) for o in outs)
        assert flag in outs[-1].record["flags"] and outs[-1].record["lambda_axis"] == [0.0, 0.0, 0.0]
    again = rig.run(DT, np.array([0.021, 0.001, 0.004]), Surgeme.PUSH)[-1]
    assert again.record["tau_h"] == pytest.approx([0.021, 0.001, 0.004], abs=1e-15)  # restarted at x_cmd


def test_estimate_outside_the_workspace_is_clipped_and_flagged() -> None:
    rig = Rig(CiacBlender(config(), LinearRampConfidence(0.01)), np.array([0.0, 0.0, 0.003]))
    out = rig.run(0.5, np.array([0.2, 0.0, 0.003]), Surgeme.OTHER)[-1]
    assert out.target[0] == 0.09 and "tau_h_clipped" in out.record["flags"]


def test_markers_lost_give_the_operator_full_control() -> None:
    conf = BetaConfidence(window=10, w1=1.0, w0=1.0, alpha0=1.0, beta0=1.0)
    rig = Rig(CiacBlender(config(), conf), np.array([0.015, 0.0, 0.003]))
    x_cmd = np.array([0.019, 0.0, 0.003])
    for _ in range(10):
        rig.run(DT, x_cmd, Surgeme.PUSH, vision=(True, True))
    for _ in range(10):
        out = rig.run(DT, x_cmd, Surgeme.PUSH, vision=(False, False))[-1]
    rig.run(0.5, x_cmd, Surgeme.PUSH)
    out = rig.run(DT, x_cmd, Surgeme.PUSH)[-1]
    assert out.record["lambda"] == 0.0 and out.target == pytest.approx(x_cmd, abs=1e-9)


def test_a_silent_camera_drives_lambda_to_its_floor() -> None:
    conf = BetaConfidence(window=15, w1=1.0, w0=1.0, alpha0=1.0, beta0=1.0)
    rig = Rig(CiacBlender(config(frame_timeout=0.1, frame_period=0.02), conf), np.array([0.015, 0.0, 0.003]))
    x_cmd = np.array([0.017, 0.0, 0.003])
    for _ in range(20):  # markers in view at 30 Hz
        rig.run(DT, x_cmd, Surgeme.PUSH, vision=(True, True))
        rig.run(1 / 30 - DT, x_cmd, Surgeme.PUSH)
    rig.run(DT, x_cmd, Surgeme.PUSH, vision=(True, True))
    assert conf.value == 0.8  # then the feed stops: misses at 0.1, 0.12, ..., 0.38 s after the last frame
    outs = rig.run(0.37, x_cmd, Surgeme.PUSH)
    assert outs[-1].record["lambda"] > 0.0 and outs[-1].record["flags"] == ["camera_timeout"]
    assert "camera_timeout" not in outs[90].record["flags"] and "camera_timeout" in outs[110].record["flags"]
    outs = rig.run(0.02, x_cmd, Surgeme.PUSH)
    assert outs[-1].record["lambda"] == conf.floor == 0.0
    back = rig.run(DT, x_cmd, Surgeme.PUSH, vision=(True, False))[-1]
    assert back.record["flags"] == [] and back.record["lambda"] > 0.0


def test_no_camera_configured_means_no_timeout() -> None:
    rig = Rig(CiacBlender(config(frame_timeout=None), LinearRampConfidence(1.0)), np.zeros(3))
    assert rig.run(1.0, np.zeros(3), Surgeme.PUSH)[-1].record["flags"] == []


def test_orientation_pedal_aligns_the_needle_plane_at_the_turn_rate() -> None:
    rig = Rig(CiacBlender(config(turn_rate=0.5), LinearRampConfidence(0.01)), np.array([0.015, 0.0, 0.003]))
    R_cmd = Rotation.from_euler("xyz", [0.3, 1.2, 0.2]).as_matrix()
    x_cmd = np.array([0.015, 0.0, 0.003])
    normal = np.array([0.0, 0.0, 1.0])
    start_error = needle_plane_error(R_cmd, normal)
    idle = rig.run(0.3, x_cmd, Surgeme.PUSH, R_cmd=R_cmd)[-1]
    assert idle.orientation is None  # without the pedal the operator's orientation rules
    outs = rig.run(0.2, x_cmd, Surgeme.PUSH, R_cmd=R_cmd, orientation_pedal=True)
    assert outs[-1].record["perp_error"] == pytest.approx(start_error - 0.1, abs=1e-6)  # 0.5 rad/s * 0.2 s
    outs = rig.run(start_error / 0.5, x_cmd, Surgeme.PUSH, R_cmd=R_cmd, orientation_pedal=True)
    assert outs[-1].record["perp_error"] == pytest.approx(0.0, abs=1e-6)
    other = rig.run(0.3, x_cmd, Surgeme.OTHER, R_cmd=R_cmd, orientation_pedal=True)  # Other after the dwell
    assert 0.0 < other[-1].record["perp_error"] < start_error  # not an aligning paradigm: turning back
    back = rig.run(start_error / 0.5, x_cmd, Surgeme.OTHER, R_cmd=R_cmd)
    assert back[-1].orientation is None  # handed back once within release_angle
    assert "bad_orientation" in rig.run(DT, x_cmd, Surgeme.PUSH, R_cmd=np.eye(3) * 2)[-1].record["flags"]


def test_contract_errors() -> None:
    blender = CiacBlender(config(), LinearRampConfidence(1.0))
    with pytest.raises(RuntimeError, match="before reset"):
        blender.step(0.0, Z, Z, Z, None)
    blender.reset(1.0, np.zeros(3))
    with pytest.raises(ValueError, match="non-decreasing"):
        blender.step(0.5, Z, Z, Z, None)
    with pytest.raises(ValueError, match="reset needs"):
        blender.reset(0.0, np.array([math.nan, 0, 0]))
    with pytest.raises(ValueError, match="entry point 2"):
        config(entry_points=((0.0, 0.0, 0.0), (0.5, 0.0, 0.0)))
    with pytest.raises(ValueError, match="pull_height"):
        config(pull_height=1.0)


def test_record_has_the_fields_the_recorder_needs() -> None:
    rig = Rig(CiacBlender(config(), LinearRampConfidence(1.0)), np.array([0.015, 0.0, 0.003]))
    rec = rig.run(0.5, np.array([0.016, 0.0, 0.003]), Surgeme.PUSH)[-1].record
    assert {"t", "lambda", "lambda_axis", "tau_r", "tau_h", "target", "u_h", "surgeme", "surgeme_raw",
            "paradigm", "j", "done", "stage", "perp_error", "flags"} <= rec.keys()
    assert rec["surgeme"] == rec["surgeme_raw"] == rec["paradigm"] == int(Surgeme.PUSH)


def test_each_tick_record_keeps_its_values_after_later_ticks() -> None:
    """The record hands over the tick's own lists without copies: no later tick may change them
    (hand-back freezes, holds under clutch, a Pull latch)."""
    import copy

    rig = Rig(CiacBlender(config(intent_backend="filterpy"), LinearRampConfidence(0.2)), np.array([0.02, 0.01, 0.01]))
    x_cmd = np.array([0.022, 0.012, 0.012])
    kept, snapshots = [], []
    for surgeme, kw in ((Surgeme.POSITIONING, {}), (Surgeme.PUSH, {}), (Surgeme.PUSH, {"clutch": True}),
                        (Surgeme.PULL, {}), (Surgeme.HAND_OFF, {}), (Surgeme.OTHER, {})):
        for out in rig.run(0.4, x_cmd, surgeme, **kw):
            kept.append(out.record)
            snapshots.append(copy.deepcopy(out.record))
    assert kept == snapshots
    assert {"clutch"} <= {f for r in kept for f in r["flags"]}
