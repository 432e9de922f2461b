"""The paper's published figures that the simulated studies are set beside.

Table II (target reaching, 4 participants per controller, reach and precise
insertion time per entry point, mean +- std in s) and Table III (four-throw suture,
7 novices as mean +- std, 1 intermediate and 1 expert as single values). None of
these numbers is used to compute anything: they are printed next to the harness's.
"""
from __future__ import annotations

#: Table II: controller -> (per entry point (mean, std) x 4, total (mean, std)), s.
TABLE_II: dict[str, tuple[tuple[tuple[float, float], ...], tuple[float, float]]] = {
    "traditional": (((61.0, 6.8), (61.0, 33.3), (41.0, 10.6), (84.8, 72.8)), (61.9, 39.6)),
    "ciac": (((25.0, 5.4), (45.0, 24.4), (39.5, 13.5), (35.0, 9.8)), (36.1, 15.4)),
}
TABLE_II_P = 0.004  # Wilcoxon rank-sum between the controllers

#: Table III rows in the paper's order: key -> label.
TABLE_III_ROWS: dict[str, str] = {
    "push_perpendicularity_deg": "Avg. perpendicularity error in Push (deg)",
    "online_accuracy_pct": "Real-time classification accuracy (%)",
    "positioning_time_s": "Avg. Positioning time (s)",
    "push_time_s": "Avg. Push time (s)",
    "pull_time_s": "Avg. Pull time (s)",
    "hand_off_time_s": "Avg. Hand-off time (s)",
    "throw_time_s": "Avg. throw time (s)",
    "total_time_s": "Total suturing time (s)",
}

#: Table III: row -> skill -> controller -> (mean, std or None); None where the paper has "---".
_N = None
TABLE_III: dict[str, dict[str, dict[str, tuple[float, float | None] | None]]] = {
    "push_perpendicularity_deg": {"novice": {"traditional": (28.83, 10.11), "ciac": (7.27, 5.26)},
                                  "intermediate": {"traditional": (21.98, _N), "ciac": (4.25, _N)},
                                  "expert": {"traditional": (34.47, _N), "ciac": (2.19, _N)}},
    "online_accuracy_pct": {"novice": {"traditional": _N, "ciac": (65.50, 15.25)},
                            "intermediate": {"traditional": _N, "ciac": (67.37, _N)},
                            "expert": {"traditional": _N, "ciac": (67.17, _N)}},
    "positioning_time_s": {"novice": {"traditional": (26.31, 18.99), "ciac": (19.94, 9.23)},
                           "intermediate": {"traditional": (24.82, _N), "ciac": (22.87, _N)},
                           "expert": {"traditional": (36.95, _N), "ciac": (32.93, _N)}},
    "push_time_s": {"novice": {"traditional": (43.07, 18.97), "ciac": (38.05, 21.95)},
                    "intermediate": {"traditional": (42.00, _N), "ciac": (47.83, _N)},
                    "expert": {"traditional": (47.33, _N), "ciac": (40.07, _N)}},
    "pull_time_s": {"novice": {"traditional": (76.91, 40.68), "ciac": (48.26, 17.35)},
                    "intermediate": {"traditional": (65.65, _N), "ciac": (50.97, _N)},
                    "expert": {"traditional": (87.10, _N), "ciac": (66.12, _N)}},
    "hand_off_time_s": {"novice": {"traditional": (54.09, 19.21), "ciac": (35.29, 14.17)},
                        "intermediate": {"traditional": (36.86, _N), "ciac": (27.68, _N)},
                        "expert": {"traditional": (74.84, _N), "ciac": (49.66, _N)}},
    "throw_time_s": {"novice": {"traditional": (222.70, 73.80), "ciac": (155.94, 40.41)},
                     "intermediate": {"traditional": (214.66, _N), "ciac": (181.15, _N)},
                     "expert": {"traditional": (290.27, _N), "ciac": (218.46, _N)}},
    "total_time_s": {"novice": {"traditional": (892.18, 204.53), "ciac": (652.55, 158.71)},
                     "intermediate": {"traditional": (859.01, _N), "ciac": (724.95, _N)},
                     "expert": {"traditional": (1161.51, _N), "ciac": (873.87, _N)}},
}
#: The novices' Wilcoxon signed-rank results the paper states (p < 0.001 each); others not given.
TABLE_III_P: dict[str, str] = {"push_perpendicularity_deg": "< 0.001", "throw_time_s": "< 0.001",
                               "pull_time_s": "< 0.001", "hand_off_time_s": "< 0.001"}

#: Recognition: 5-fold on STITCHES after EMA + threshold, and online with the study's users.
STITCHES_5FOLD_ACCURACY = 0.8119
ONLINE_ACCURACY = 0.655
