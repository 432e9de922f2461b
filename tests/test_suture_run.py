"""A seeded one-throw suture on the emulated rig (every link real, no camera to keep it short):
every surgeme in the paper's order, the needle through the tissue and back in the CHENA, and
the metrics and 20 Hz arrays the dataset and study build on."""
from __future__ import annotations

import numpy as np
import pytest

from controller.recognition.features import KINEMATIC_COLUMNS
from controller.surgeme import Surgeme
from harness.scenarios import load_scenario
from harness.suture.runner import ROW_EVERY, run_suture


@pytest.fixture(scope="module")
def one_throw():
    scenario = load_scenario("four-throw-suture")
    scenario = scenario.model_copy(update={"endoscope": scenario.endoscope.model_copy(update={"enabled": False}),
                                           "time_limit": 90.0})
    return run_suture(scenario, seed=3, controller="traditional", skill="expert", throws=1)


def test_one_throw_completes_with_every_surgeme_in_order(one_throw):
    r = one_throw
    assert r.completed and r.throws_completed == 1
    labels = r.labels_20hz
    order = [int(labels[0])] + [int(b) for a, b in zip(labels[:-1], labels[1:]) if a != b]
    assert order == [Surgeme.POSITIONING, Surgeme.PUSH, Surgeme.PULL, Surgeme.OTHER, Surgeme.HAND_OFF]
    assert all(r.surgeme_times_s[s.label] > 0.5 for s in Surgeme)
    assert r.total_time_s == pytest.approx(sum(r.surgeme_times_s.values()), abs=1e-6)
    assert r.throw_times_s == [pytest.approx(r.total_time_s, abs=1e-6)]


def test_the_needle_goes_through_and_comes_back_to_the_chena(one_throw):
    kinds = [e["kind"] for e in one_throw.needle_events]
    passage = [k for k in kinds if k not in ("withdrawn",)]
    last_insert = len(passage) - 1 - passage[::-1].index("inserted")
    assert passage[last_insert:] == ["inserted", "emerged", "grasped", "released", "extracted", "grasped", "handed_off"]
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
    # slave-right rotation (columns 58-66, 1-based) is a rotation matrix; gripper columns follow the jaws
    R = r.kinematics_20hz[:, 60:69].reshape(-1, 3, 3)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-6)
    data = r.to_json()
    assert "kinematics_20hz" not in data and data["throws_completed"] == 1 and data["real_time_factor"] > 0
