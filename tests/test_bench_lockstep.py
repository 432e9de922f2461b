"""`ciac-harness bench` on the suture with everything on: its keys and per-part table, every
figure a finite number (the timings themselves are never asserted), and the CPU table's
rows adding up to its totals."""
from __future__ import annotations

import json
import math

from harness.benchmarks.lockstep import PARTS, lockstep_figures
from harness.lockstep.cpu_use import CAMERA_PROCESS, OTHER_THREADS
from harness.cli import main as cli_main

KEYS = ("real_time_factor", "controller_update_median_us", "controller_update_p99_us", "master_links_median_us",
        "physics_median_us", "physics_only_s", "physics_only_real_time_factor", "run_to_physics_ratio")


def test_the_suture_bench_has_the_keys_and_a_finite_table_for_every_part():
    figures = lockstep_figures("four-throw-suture", floor_ticks=0, controller="ciac", time_limit=3.3)  # the classifier runs once its 3 s window is full
    assert figures["scenario"] == "four-throw-suture" and figures["ticks"] == 3300
    assert all(math.isfinite(figures[key]) and figures[key] > 0 for key in KEYS)
    table = figures["parts"]
    assert list(table) == [label for label, _, _ in PARTS]
    assert all(table[label]["count"] == 3300 for label, _, per in PARTS if per == "tick")
    for label in ("camera render (process)", "marker detection (worker)"):
        assert table[label]["count"] >= 90 and math.isfinite(table[label]["median_us"])  # 30 Hz
    assert table["recogniser job (worker)"]["count"] >= 1
    assert all(math.isfinite(row["total_s"]) and row["total_s"] >= 0 for row in table.values())
    cpu = figures["cpu"]
    assert list(cpu) == ["tick loop", "recognition thread", "vision thread", OTHER_THREADS, CAMERA_PROCESS]
    assert 0.0 < cpu["tick loop"]["cpu_s"] <= figures["wall_s"] * 1.01  # one thread: at most its wall time
    assert cpu[CAMERA_PROCESS]["cpu_s"] > 0.0  # it drew and tracked about 100 frames
    total = sum(row["cpu_s"] for row in cpu.values())
    assert math.isclose(figures["cpu_s_per_simulated_s"], total / figures["simulated_s"])
    assert math.isclose(figures["cpu_bound_real_time_factor"], figures["cores"] / figures["cpu_s_per_simulated_s"])
    assert all(math.isclose(row["ms_per_simulated_s"], 1e3 * row["cpu_s"] / figures["simulated_s"]) for row in cpu.values())


def test_the_command_prints_the_table_and_writes_the_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert cli_main(["bench", "--time-limit", "0.2", "--floor-ticks", "20", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "controller update" in printed and "whole tick" in printed and "CPU by thread or process" in printed
    figures = json.loads(out.read_text())
    assert figures["scenario"] == "target-reaching" and figures["parts"]["camera render (process)"]["count"] == 0
    assert all(math.isfinite(figures[key]) for key in (*KEYS, "floor_total_us", "logic_us_per_tick",
                                                       "cpu_s_per_simulated_s", "cpu_bound_real_time_factor"))
    assert figures["cpu"]["tick loop"]["cpu_s"] > 0.0 and CAMERA_PROCESS not in figures["cpu"]  # reaching draws no frame
