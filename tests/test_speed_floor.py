"""The real-parts floor of `ciac-harness bench` moves real bytes and steps real physics."""
import math

from harness.benchmarks.speed_floor import measure_floor


def test_floor_reports_each_part_and_the_bound_it_sets():
    floor = measure_floor(ticks=50)
    parts = [floor[f"floor_{name}_us"] for name in ("tcp", "bus", "physics")]
    assert all(math.isfinite(v) and v > 0.0 for v in parts)
    assert math.isclose(floor["floor_total_us"], sum(parts))
    assert math.isclose(floor["floor_real_time_factor_bound"], 1000.0 / floor["floor_total_us"])
