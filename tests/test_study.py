"""The study's statistics on constructed participants (no simulation)."""
import numpy as np
import pytest
from scipy import stats

from harness.study.statistics import summarise_reaching as summarise


def _run(controller, seed, trials, reaches):
    return {"seed": seed, "controller": controller, "completed": True, "trial_times_s": trials,
            "reach_times_s": reaches, "success": [True] * 4, "wall_s": 1.0, "sim_s": 10.0}


def test_means_and_rank_sum_per_controller():
    runs = [
        _run("traditional", 1, [6.0, 7.0, 8.0, 9.0], [2.0, 2.5, 3.0, None]),
        _run("traditional", 2, [5.0, 6.0, 7.0, 8.0], [2.0, 2.0, 2.0, 2.0]),
        _run("ciac", 1, [4.0, 5.0, 6.0, 7.0], [1.0, 1.5, 2.0, 2.5]),
        _run("ciac", 2, [3.0, 4.0, 5.0, 6.0], [1.0, 1.0, 1.0, 1.0]),
    ]
    summary = summarise(runs)
    trad, ciac = summary["controllers"]["traditional"], summary["controllers"]["ciac"]
    assert trad["total_mean_s"] == pytest.approx(7.0) and ciac["total_mean_s"] == pytest.approx(5.0)
    assert trad["total_per_entry_mean_s"] == pytest.approx([5.5, 6.5, 7.5, 8.5])
    assert trad["reach_mean_s"] == pytest.approx(np.mean([2.0, 2.5, 3.0, 2.0, 2.0, 2.0, 2.0]))  # None left out
    expected = stats.ranksums([6, 7, 8, 9, 5, 6, 7, 8], [4, 5, 6, 7, 3, 4, 5, 6])
    assert summary["ranksum"]["p_value"] == pytest.approx(expected.pvalue)
    assert summary["ranksum"]["statistic"] > 0  # traditional slower


def test_table_ii_report_sets_the_papers_figures_beside(tmp_path):
    from harness.study.report import write_reaching_report
    from harness.study.tables import table_ii

    runs = [_run("traditional", 1, [6.0, 7.0, 8.0, 9.0], [2.0, 2.5, 3.0, 2.0]),
            _run("traditional", 2, [5.0, 6.0, 7.0, 8.0], [2.0, 2.0, 2.0, 2.0]),
            _run("ciac", 1, [4.0, 5.0, 6.0, 7.0], [1.0, 1.5, 2.0, 2.5]),
            _run("ciac", 2, [3.0, 4.0, 5.0, 6.0], [1.0, 1.0, 1.0, 1.0])]
    summary = summarise(runs)
    table = table_ii(summary)
    assert "| Traditional (harness) | 5.50 ± 0.71 | 6.50 ± 0.71 |" in table
    assert "| C-IAC (paper) | 25.0 ± 5.4 | 45.0 ± 24.4 | 39.5 ± 13.5 | 35.0 ± 9.8 | 36.1 ± 15.4 |" in table
    assert "| rank-sum, reach + insert |" in table and "| 0.004 | -29 % | -42 % |" in table
    out = write_reaching_report(runs, summary, tmp_path / "r", {"participants": 2, "first_seed": 1})
    assert sorted(p.name for p in out.iterdir()) == ["entry_points.png", "results.json", "summary.md"]
    assert table in (out / "summary.md").read_text()
