"""Seeded one-throw sutures on the emulated rig (every link real, no camera to keep them short),
with a quick operator (an expert with shorter reaction and movement times): every surgeme in
the paper's order, the needle through the tissue and back in the CHENA, the metrics and 20 Hz
arrays the dataset and study build on, C-IAC's needle-plane alignment, and the classifier path."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from controller.recognition.features import KINEMATIC_COLUMNS, Normalisation
from controller.recognition.model import SurgemeTransformer, save_model
from controller.surgeme import Surgeme
from harness.suture.skill import SKILLS, SutureSkill
from harness.scenarios import Scenario, load_scenario
from harness.suture.report import write_suture_run_report
from harness.suture.runner import ROW_EVERY, run_suture

EXPERT = SKILLS["expert"]
QUICK = EXPERT.model_copy(update={
    "reach": EXPERT.reach.model_copy(update={"reaction_time": 0.12, "fitts_a": 0.15, "fitts_b": 0.1, "dwell": 0.15}),
    "push_rate": 0.8, "grip_time": 0.2, "rotation_rate": 3.0, "rotation_a": 0.15, "hesitation_probability": 0.0,
})


def _scenario(time_limit: float = 60.0) -> Scenario:
    scenario = load_scenario("four-throw-suture")
    return scenario.model_copy(update={"endoscope": scenario.endoscope.model_copy(update={"enabled": False}),
                                       "ciac": scenario.ciac.model_copy(update={"confidence": "ramp"}),
                                       "time_limit": time_limit})


@pytest.fixture(scope="module")
def one_throw(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_throw")
    return run_suture(_scenario(), seed=3, controller="traditional", skill=QUICK, throws=1, out_dir=out)


def test_one_throw_completes_with_every_surgeme_in_order(one_throw):
    r = one_throw
    assert isinstance(QUICK, SutureSkill) and r.skill == "custom"
    assert r.completed and r.throws_completed == 1
    labels = r.labels_20hz
    order = [int(labels[0])] + [int(b) for a, b in zip(labels[:-1], labels[1:]) if a != b]
    assert order == [Surgeme.POSITIONING, Surgeme.PUSH, Surgeme.PULL, Surgeme.OTHER, Surgeme.HAND_OFF]
    assert all(r.surgeme_times_s[s.label] > 0.5 for s in Surgeme)
    assert r.total_time_s == pytest.approx(sum(r.surgeme_times_s.values()), abs=1e-6)
    assert r.throw_times_s == [pytest.approx(r.total_time_s, abs=1e-6)]


def test_the_needle_goes_through_and_comes_back_to_the_chena(one_throw):
    kinds = [e["kind"] for e in one_throw.needle_events if e["kind"] != "withdrawn"]
    last_insert = len(kinds) - 1 - kinds[::-1].index("inserted")
    assert kinds[last_insert:] == ["inserted", "emerged", "left_in_tissue", "grasped", "taken", "extracted",
                                   "grasped", "handed_off"]
    exit_event = next(e for e in one_throw.needle_events if e["kind"] == "emerged")
    assert exit_event["point"][1] > 0.0  # out on the far side of the wound (y > 0)


def test_metrics_and_arrays(one_throw):
    r = one_throw
    perp = r.push_perpendicularity_deg
    assert 0.0 <= perp["mean"] <= perp["max"] <= 90.0 and perp["std"] >= 0.0
    assert r.online_accuracy is None and r.surgeme_source == "ground_truth"
    assert r.lambda_stats == {"mean": None, "std": None, "min": None, "max": None}  # no C-IAC
    n = len(r.labels_20hz)
    assert r.kinematics_20hz.shape == (n, KINEMATIC_COLUMNS)
    assert np.all(np.isfinite(r.kinematics_20hz))
    assert np.allclose(np.diff(r.timeline["time"]), ROW_EVERY * 0.001)
    assert (r.timeline["predicted"] == -1).all()
    # PSM1 (slave right) rotation, 1-based columns 61-69, is a rotation matrix
    R = r.kinematics_20hz[:, 60:69].reshape(-1, 3, 3)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-6)
    data = r.to_json()
    assert "kinematics_20hz" not in data and data["throws_completed"] == 1 and data["real_time_factor"] > 0


def test_ciac_with_the_pedal_keeps_the_needle_plane_perpendicular_in_push():
    r = run_suture(_scenario(time_limit=9.0), seed=3, controller="ciac", skill=QUICK, throws=1)  # through Push
    assert r.surgeme_times_s["Push"] > 2.0
    assert any(e["kind"] == "emerged" for e in r.needle_events)
    assert r.push_perpendicularity_deg["max"] < 5.0  # the aligner turns the plane to the wound
    lam = r.lambda_stats
    assert 0.0 <= lam["min"] <= lam["mean"] <= lam["max"] <= 0.8 + 1e-9  # the ramp to lam_max (no camera)
    assert lam["max"] == pytest.approx(0.8)


def test_a_model_file_drives_the_classifier_and_its_accuracy_is_measured(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "untrained.model"
    save_model(SurgemeTransformer(normalisation=Normalisation.identity()), path)
    r = run_suture(_scenario(time_limit=4.0), seed=3, controller="ciac", skill=QUICK, throws=1, model=path)
    assert not r.completed and r.surgeme_source == f"model:{path}"
    truth, predicted = r.timeline["truth"], r.timeline["predicted"]
    assert r.online_accuracy == pytest.approx(float(np.mean(truth == predicted)))
    assert set(predicted.tolist()) <= {-1, 0, 1, 2, 3, 4}
    assert (predicted[:50] == -1).all()  # nothing before the first full 3 s window


def test_same_seed_same_run_bit_for_bit(one_throw, tmp_path):
    """The first second again, same seed: the same 20 Hz kinematics as the full run, bit for bit."""
    again = run_suture(_scenario(time_limit=1.0), seed=3, controller="traditional", skill=QUICK, throws=1,
                       out_dir=tmp_path)
    n = len(again.labels_20hz)
    assert n == 20 and again.total_time_s is None and not again.completed
    assert np.array_equal(again.kinematics_20hz, one_throw.kinematics_20hz[:n])
    assert len(again.command_digest) == 64 and (tmp_path / "run.mcap").stat().st_size > 0


def test_the_report_folder_holds_the_summary_the_figures_and_the_recording(one_throw):
    out = write_suture_run_report(one_throw, Path(one_throw.recording).parent)
    summary = (out / "summary.md").read_text()
    assert f"{one_throw.total_time_s:.1f}" in summary
    assert (out / "timeline.png").stat().st_size > 10_000 and (out / "run.mcap").exists()
    assert json.loads((out / "result.json").read_text())["throws_completed"] == 1
