"""Training pipeline: folds, windows, a tiny run that must learn, determinism, the CLI end to end."""
import json

import numpy as np
import pytest
import torch

from controller.recognition.model import load_model, save_model
from harness.cli import main
from harness.datasets.stitches import write_stitches
from harness.training.config import TrainConfig
from harness.training.evaluation import predict_recording, raw_accuracy, summarise
from harness.training.folds import inner_split, kfold, leave_one_user_out
from harness.training.synthetic import synthetic_recordings
from harness.training.trainer import WindowBank, class_weights, train_model


def test_kfold_splits_whole_recordings_evenly():
    recordings = synthetic_recordings(10, 61, seed=0, users=3)
    folds = kfold(recordings, 5, seed=1)
    assert [len(f.test) for f in folds] == [2] * 5
    tested = [r.name for f in folds for r in f.test]
    assert sorted(tested) == sorted(r.name for r in recordings)
    for f in folds:
        assert not {r.name for r in f.train} & {r.name for r in f.test} and len(f.train) == 8
    assert [f.name for f in kfold(recordings, 5, seed=1)] == [f.name for f in folds]
    with pytest.raises(ValueError):
        kfold(recordings, 11)


def test_leave_one_user_out_holds_out_each_user():
    recordings = synthetic_recordings(7, 61, seed=0, users=3)
    folds = leave_one_user_out(recordings)
    assert [f.name for f in folds] == ["user A", "user B", "user C"]
    for f in folds:
        user = f.name.split()[1]
        assert {r.user for r in f.test} == {user} and user not in {r.user for r in f.train}
    with pytest.raises(ValueError, match="at least 2 users"):
        leave_one_user_out(synthetic_recordings(3, 61, seed=0, users=1))


def test_window_bank_labels_a_window_by_its_last_step():
    recordings = synthetic_recordings(2, 100, seed=3)
    bank = WindowBank(recordings, window=60)
    assert len(bank) == 2 * 41
    x, y = bank.batch(np.array([0, 40, 41]))
    np.testing.assert_array_equal(x[0].numpy(), recordings[0].features[0:60].astype(np.float32))
    np.testing.assert_array_equal(x[2].numpy(), recordings[1].features[0:60].astype(np.float32))
    assert y.tolist() == [recordings[0].labels[59], recordings[0].labels[99], recordings[1].labels[59]]
    epoch = bank.epoch(3, np.random.default_rng(0))
    assert len(set(bank._phase[epoch] % 3)) == 1 and len(epoch) in (27, 28)


def test_class_weights_favour_rare_classes():
    w = class_weights(np.array([0] * 90 + [1] * 10))
    assert w[1] / w[0] == pytest.approx(3.0)
    assert w[2] == w[3] == w[4] == 1.0  # absent classes


_TINY = TrainConfig(epochs=6, stride=5, batch_size=16, learning_rate=2e-3)


@pytest.fixture(scope="module")
def tiny_run():
    train = synthetic_recordings(8, 300, seed=1, segment_steps=(80, 200))
    test = synthetic_recordings(3, 300, seed=2, segment_steps=(80, 200))
    model = train_model(train, _TINY, strategy=2).model
    return model, summarise([predict_recording(model, r) for r in test])


def test_a_tiny_run_learns_a_separable_task(tiny_run):
    _, summary = tiny_run
    assert summary["windows"] == 3 * 241
    assert summary["accuracy_raw"] > 0.9
    assert summary["accuracy_ema"] > 0.8 and summary["undecided_ema"] < 0.05


def test_training_is_deterministic():
    recordings = synthetic_recordings(2, 120, seed=5)
    config = TrainConfig(epochs=1, stride=4, batch_size=8, seed=11, validation_fraction=0.0)
    a, b = train_model(recordings, config, 2).model, train_model(recordings, config, 2).model
    c = train_model(recordings, TrainConfig(epochs=1, stride=4, batch_size=8, seed=12, validation_fraction=0.0), 2).model
    for (name, pa), pb, pc in zip(a.state_dict().items(), b.state_dict().values(), c.state_dict().values()):
        assert torch.equal(pa, pb), name
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.state_dict().values(), c.state_dict().values()))


def test_train_and_evaluate_commands_end_to_end(tmp_path, capsys):
    data = tmp_path / "stitches"
    data.mkdir()
    for rec in synthetic_recordings(4, 150, seed=9):
        write_stitches(data / f"{rec.name}.txt", rec)
    out, report_path = tmp_path / "out", tmp_path / "report.json"
    code = main(["train", "--dataset", f"stitches:{data}", "--strategy", "2", "--folds", "louo",
                 "--epochs", "1", "--out", str(out), "--seed", "3", "--json", str(report_path), "--stride", "6",
                 "--final"])
    assert code == 0
    report = json.loads(report_path.read_text())
    assert report == json.loads((out / "report.json").read_text())
    assert [f["held_out"] for f in report["per_fold"]] == ["user A", "user B"]
    assert report["overall"]["windows"] == 4 * 91
    assert sum(map(sum, report["overall"]["confusion_ema"])) == 4 * 91
    assert (out / "confusion.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    model = load_model(out / "fold-1.srm")
    assert model.strategy == 2
    assert load_model(report["final"]["model"]).strategy == 2
    assert "overall" in capsys.readouterr().out

    eval_json = tmp_path / "eval.json"
    code = main(["evaluate", "--model", str(out / "fold-1.srm"), "--dataset", f"stitches:{data}",
                 "--json", str(eval_json), "--post", "ema,grammar"])
    assert code == 0
    evaluation = json.loads(eval_json.read_text())
    assert [r["name"] for r in evaluation["per_recording"]] == [
        "Synthetic_A001", "Synthetic_A003", "Synthetic_B002", "Synthetic_B004"]
    # the held-out user A recordings score exactly as in the cross-validation of fold 1
    fold_a = report["per_fold"][0]
    a_steps = [r for r in evaluation["per_recording"] if r["name"].startswith("Synthetic_A")]
    assert sum(r["windows"] for r in a_steps) == fold_a["windows"]
    for kind in ("ema", "grammar"):  # the saved file filters exactly as the model in memory did
        correct = sum(r[f"accuracy_{kind}"] * r["windows"] for r in a_steps)
        assert correct == pytest.approx(fold_a[f"accuracy_{kind}"] * fold_a["windows"])


def test_bad_dataset_spec_is_a_clear_error(tmp_path, capsys):
    assert main(["train", "--dataset", f"kinect:{tmp_path}", "--out", str(tmp_path / "o")]) == 2
    assert "jigsaws:PATH or stitches:PATH" in capsys.readouterr().err


def test_the_inner_split_never_holds_the_test_users(tmp_path):
    recordings = synthetic_recordings(12, 61, seed=0, users=4)
    for fold in leave_one_user_out(recordings):
        split = inner_split(fold.train, 0.2, seed=0)
        held_out = {r.user for r in fold.test}
        assert split.by == "user"
        assert len({r.user for r in split.validation}) == 1  # round(0.2 * 3) = 1 of the 3 training users
        assert not {r.user for r in split.validation} & held_out
        assert not {r.user for r in split.validation} & {r.user for r in split.train}
        assert sorted(r.name for r in split.train + split.validation) == sorted(r.name for r in fold.train)
    one_user = synthetic_recordings(10, 61, seed=0, users=1)
    for fold in kfold(one_user, 5, seed=0):
        split = inner_split(fold.train, 0.2, seed=0)
        assert split.by == "recording" and len(split.validation) == 2 and len(split.train) == 6
        assert not {r.name for r in split.validation} & {r.name for r in fold.test}


def test_training_keeps_the_best_validation_epoch_and_same_seed_gives_same_bytes(tmp_path):
    recordings = synthetic_recordings(6, 160, seed=5, users=3, segment_steps=(40, 80))
    folds = leave_one_user_out(recordings)
    config = TrainConfig(epochs=4, stride=4, batch_size=16, learning_rate=2e-3, seed=3)
    trained = train_model(folds[0].train, config, 2)
    assert trained.by == "user" and len(trained.validation_accuracy) == 4
    assert {name[len("Synthetic_")] for name in trained.validation} <= {"B", "C"}  # never A, the fold's test user
    assert trained.epoch == 1 + int(np.argmax(trained.validation_accuracy))
    validation = [r for r in folds[0].train if r.name in trained.validation]
    assert raw_accuracy(trained.model, validation, config.stride) == max(trained.validation_accuracy)
    assert trained.model.grammar is not None and trained.model.grammar.counts.sum() == 4 * 159
    again = train_model(folds[0].train, config, 2)
    save_model(trained.model, tmp_path / "a.srm", {"epoch": trained.epoch})
    save_model(again.model, tmp_path / "b.srm", {"epoch": again.epoch})
    assert (tmp_path / "a.srm").read_bytes() == (tmp_path / "b.srm").read_bytes()


def test_train_reports_both_filters_and_the_chosen_epochs(tmp_path, capsys):
    data = tmp_path / "stitches"
    data.mkdir()
    for rec in synthetic_recordings(6, 150, seed=4, users=1):
        write_stitches(data / f"{rec.name}.txt", rec)
    report_path = tmp_path / "r.json"
    assert main(["train", "--dataset", f"stitches:{data}", "--folds", "3", "--epochs", "2", "--stride", "6",
                 "--out", str(tmp_path / "out"), "--json", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    overall = report["overall"]
    assert set(report["post"]) == {"ema", "grammar"}
    for key in ("accuracy_raw", "accuracy_ema", "accuracy_grammar", "fold_mean_accuracy_grammar"):
        assert 0.0 <= overall[key] <= 1.0
    assert set(overall["recall_grammar"]) == {"Positioning", "Push", "Pull", "Hand-off", "Other"}
    for fold in report["per_fold"]:
        assert fold["selected_by"] == "recording" and fold["epoch"] in (1, 2) and len(fold["validation"]) == 1
        assert not set(fold["validation"]) & set(fold["test"])
        assert load_model(fold["model"]).grammar is not None
    out = " ".join(capsys.readouterr().out.split())  # rich wraps at the console's width
    assert f"chosen epochs {[f['epoch'] for f in report['per_fold']]}" in out and "grammar HMM" in out


@pytest.mark.parametrize("strategy", [1, 2])
def test_the_held_out_jigsaws_command_runs_on_the_distributed_layout(tmp_path, strategy):
    """The command of harness/models/README.md for the held-out JIGSAWS run, on a small task
    folder in its layout (kinematics/AllGestures at 30 Hz, transcriptions with G labels):
    leave one user out, both filters, the inner split by user."""
    rng = np.random.default_rng(strategy)
    task = tmp_path / "Suturing"
    (task / "kinematics" / "AllGestures").mkdir(parents=True)
    (task / "transcriptions").mkdir()
    segments = "1 60 G1\n61 120 G2\n121 180 G3\n181 240 G6\n241 300 G4\n301 330 G5\n331 360 G8\n"
    for user in "BCDE":
        name = f"Suturing_{user}001"
        rows = rng.normal(size=(360, 76))
        (task / "kinematics" / "AllGestures" / f"{name}.txt").write_text(
            "".join("     " + "     ".join(f"{v:.6e}" for v in row) + "\n" for row in rows))
        (task / "transcriptions" / f"{name}.txt").write_text(segments)
    out, report_path = tmp_path / f"jigsaws-s{strategy}", tmp_path / f"jigsaws-s{strategy}.json"
    assert main(["train", "--dataset", f"jigsaws:{task}", "--strategy", str(strategy), "--folds", "louo",
                 "--epochs", "1", "--post", "ema,grammar", "--stride", "6", "--out", str(out),
                 "--json", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert [f["held_out"] for f in report["per_fold"]] == ["user B", "user C", "user D", "user E"]
    for fold in report["per_fold"]:
        held_out = fold["held_out"].removeprefix("user ")
        assert fold["selected_by"] == "user" and len(fold["validation"]) == 1
        assert not fold["validation"][0].startswith(f"Suturing_{held_out}")
    assert report["overall"]["windows"] == 4 * (240 - 59)  # 360 frames at 30 Hz -> 240 steps at 20 Hz
    for key in ("accuracy_raw", "accuracy_ema", "accuracy_grammar"):
        assert 0.0 <= report["overall"][key] <= 1.0
