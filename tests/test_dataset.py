"""The dataset command's writer path: STITCHES files that read back and that `train` accepts."""
import json

import numpy as np
import pytest

from controller.surgeme import Surgeme
from harness.datasets.writer import recording_name, surgeme_labels, to_recording, write_manifest, write_run
from harness.datasets.stitches import read_stitches
from harness.training.data import load_dataset
from harness.training.folds import kfold


def _run(seed, steps=120):
    rng = np.random.default_rng(seed)
    labels = np.repeat([Surgeme.POSITIONING, Surgeme.PUSH, Surgeme.PULL, Surgeme.HAND_OFF], steps // 4)
    return {"name": recording_name("expert", seed), "operator": "expert", "seed": seed,
            "kinematics": rng.normal(size=(steps, 76)) * 1e-3, "labels": labels, "completed": True,
            "throws_completed": 1, "sim_time_s": steps / 20.0, "real_time_factor": 3.0}


def test_written_recordings_read_back_exactly_and_fold(tmp_path):
    runs = [_run(1001 + i) for i in range(5)]
    manifest = write_manifest(tmp_path, [write_run(tmp_path, r) for r in runs], {"operator": "expert"})
    assert sorted(p.name for p in tmp_path.glob("*.txt")) == [f"Suture_Expert{1001 + i}.txt" for i in range(5)]
    assert not list(tmp_path.glob(".*"))  # no temporary files left
    back = read_stitches(tmp_path / "Suture_Expert1003.txt")
    np.testing.assert_array_equal(back.kinematics, runs[2]["kinematics"])
    np.testing.assert_array_equal(back.labels, runs[2]["labels"])
    assert (back.user, back.trial) == ("Expert", "1003")
    recordings, skipped = load_dataset(f"stitches:{tmp_path}", 2)  # the spec `train --dataset` takes
    assert len(recordings) == 5 and not skipped
    assert all(len(f.test) == 1 for f in kfold(recordings, 5))
    data = json.loads((tmp_path / "dataset.json").read_text())
    assert data == manifest and data["folder_recordings"] == 5
    assert data["recordings"][0]["labels"] == {"Positioning": 30, "Push": 30, "Pull": 30, "Hand-off": 30, "Other": 0}


def test_labels_as_names_or_indices_and_bad_input_refused():
    np.testing.assert_array_equal(surgeme_labels(["Push", "Hand-off"]), [Surgeme.PUSH, Surgeme.HAND_OFF])
    np.testing.assert_array_equal(surgeme_labels(np.array([0, 4])), [0, 4])
    with pytest.raises(ValueError, match="outside the 5 surgemes"):
        surgeme_labels([0, 5])
    bad = np.zeros((3, 76))
    bad[1, 7] = np.nan
    with pytest.raises(ValueError, match="non-finite kinematics in 1 rows"):
        to_recording("novice", 7, bad, [0, 0, 0])
