"""The suture study's statistics, tables and report on constructed participants (no simulation)."""
import json

import numpy as np
import pytest
from scipy import stats

from controller.surgeme import Surgeme
from harness.study.report import write_suture_report
from harness.study.statistics import participant_metrics, signed_rank, summarise_suture
from harness.study.suture import roster, timeline_arrays
from harness.study.tables import novice_tests, table_iii

TRAD_TOTALS = [900.0, 850.0, 1000.0, 780.0, 920.0, 870.0, 990.0]
CIAC_TOTALS = [650.0, 700.0, 640.0, 600.0, 720.0, 660.0, 610.0]


def _run(name, skill, controller, seed, total, perp, accuracy=None, throws=4, completed=True):
    steps = 200
    t = np.arange(steps) / 20.0
    truth = (np.arange(steps) // 40) % 5
    return {
        "participant": name, "skill": skill, "seed": seed, "controller": controller, "completed": completed,
        "throws_completed": throws, "total_time_s": total, "sim_time_s": total, "throw_times_s": [total / throws] * throws,
        "surgeme_times_s": {"Positioning": 0.1 * total, "Push": 0.2 * total, "Pull": 0.3 * total,
                            "Hand-off": 0.25 * total, "Other": 0.15 * total},
        "push_perpendicularity_deg": {"mean": perp, "std": 1.0, "max": perp + 3},
        "online_accuracy": accuracy, "lambda_stats": {"mean": 0.5}, "real_time_factor": 2.0,
        "timeline": {"time": t, "truth": truth, "predicted": np.where(t < 1.0, -1, truth),
                     "lambda": np.clip(t / 10.0, 0, 0.8)},
        "tips": {"PSM2 (left)": np.c_[np.cos(t), np.sin(t), t] * 0.01, "PSM1 (right)": np.c_[t, t, t] * 0.001},
    }


def _study():
    runs = []
    for i, (trad, ciac) in enumerate(zip(TRAD_TOTALS, CIAC_TOTALS)):
        runs.append(_run(f"N{i + 1}", "novice", "traditional", i + 1, trad, 25.0 + i))
        runs.append(_run(f"N{i + 1}", "novice", "ciac", i + 1, ciac, 8.0 - 0.5 * i, accuracy=0.6 + 0.01 * i))
    runs.append(_run("I1", "intermediate", "traditional", 8, 860.0, 22.0))
    runs.append(_run("I1", "intermediate", "ciac", 8, 720.0, 4.0, accuracy=0.67))
    runs.append(_run("E1", "expert", "traditional", 9, 1160.0, 34.0))
    runs.append(_run("E1", "expert", "ciac", 9, 870.0, 2.0, accuracy=0.67))
    return runs


def test_roster_gives_the_papers_participants_distinct_seeds():
    people = roster()
    assert [p.name for p in people] == ["N1", "N2", "N3", "N4", "N5", "N6", "N7", "I1", "E1"]
    assert [p.seed for p in people] == list(range(1, 10))
    assert [p.skill for p in people].count("novice") == 7
    with pytest.raises(ValueError, match="not all 0"):
        roster(0, 0, 0)


def test_participant_metrics_are_per_throw_and_total_only_when_completed():
    m = participant_metrics(_run("N1", "novice", "ciac", 1, 800.0, 7.5, accuracy=0.655))
    assert m["pull_time_s"] == pytest.approx(0.3 * 800 / 4)
    assert m["throw_time_s"] == pytest.approx(200.0)
    assert m["online_accuracy_pct"] == pytest.approx(65.5)
    assert m["push_perpendicularity_deg"] == 7.5
    partial = participant_metrics(_run("N1", "novice", "ciac", 1, 300.0, 7.5, throws=2, completed=False))
    assert partial["total_time_s"] is None and partial["throw_time_s"] == pytest.approx(150.0)


def test_novice_signed_rank_matches_scipy_and_the_groups_their_means():
    summary = summarise_suture(_study())
    novices = summary["groups"]["novice"]
    assert novices["traditional"]["total_time_s"]["mean"] == pytest.approx(np.mean(TRAD_TOTALS))
    assert novices["ciac"]["total_time_s"]["std"] == pytest.approx(np.std(CIAC_TOTALS, ddof=1))
    assert summary["groups"]["expert"]["ciac"]["total_time_s"] == {"n": 1, "mean": 870.0, "std": None}
    test = summary["novice_tests"]["total_time_s"]
    expected = stats.wilcoxon(np.array(CIAC_TOTALS) - np.array(TRAD_TOTALS))
    assert test["pairs"] == 7 and test["p_value"] == pytest.approx(expected.pvalue)
    assert test["p_value"] == pytest.approx(2 / 2 ** 7)  # all 7 lower: the smallest exact two-sided p
    assert test["rank_biserial"] == pytest.approx(-1.0)
    assert summary["novice_throw_pairs_test"]["pairs"] == 28
    assert summary["novice_throw_pairs_test"]["p_value"] < 1e-4
    assert "online_accuracy_pct" not in summary["novice_tests"]


def test_signed_rank_effect_size_and_degenerate_pairs():
    mixed = signed_rank([10.0, 10.0, 10.0, 10.0], [9.0, 12.0, 7.0, None])
    # differences -1, +2, -3 (the None pair dropped): ranks 1, 2, 3 -> (2 - 4) / 6
    assert mixed["pairs"] == 3 and mixed["rank_biserial"] == pytest.approx(-1 / 3)
    same = signed_rank([1.0, 2.0], [1.0, 2.0])
    assert same["p_value"] is None and same["note"] == "no non-zero paired difference"


def test_tables_set_the_papers_figures_beside_and_check_direction():
    summary = summarise_suture(_study())
    table = table_iii(summary)
    assert "892.18 ± 204.53" in table and f"{np.mean(TRAD_TOTALS):.2f} ± " in table
    assert "| Participants (completed) | 7 (7) | 7 (7) | 1 (1) | 1 (1) | 1 (1) | 1 (1) |" in table
    tests = novice_tests(summary)
    total_line = next(line for line in tests.splitlines() if line.startswith("| Total suturing time"))
    assert "0.0156" in total_line and total_line.endswith("| yes |")


def test_timeline_from_rows_marks_undecided():
    tl = timeline_arrays([(0.0, int(Surgeme.PUSH), None, 0.0), (0.05, int(Surgeme.PUSH), int(Surgeme.PULL), 0.4)])
    np.testing.assert_array_equal(tl["predicted"], [-1, int(Surgeme.PULL)])
    np.testing.assert_allclose(tl["lambda"], [0.0, 0.4])


def test_report_folder_has_tables_json_and_figures(tmp_path):
    runs = _study()
    summary = summarise_suture(runs)
    meta = {"participants": {"novice": 7, "intermediate": 1, "expert": 1}, "throws": 4, "model": "m.srm"}
    out = write_suture_report(runs, summary, tmp_path / "report", meta)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["summary.md", "results.json", "trajectories.png", "surgeme_times.png",
                            *[f"timeline-{n}.png" for n in ["N1", "N2", "N3", "N4", "N5", "N6", "N7", "I1", "E1"]]])
    assert (out / "timeline-N1.png").read_bytes()[:4] == b"\x89PNG"
    data = json.loads((out / "results.json").read_text())
    assert len(data["runs"]) == 18 and "timeline" not in data["runs"][0]
    assert "Wilcoxon signed-rank" in (out / "summary.md").read_text()
