"""The studies' statistics: descriptive figures, the paper's tests, effect sizes.

Target reaching (Table II) compares two independent groups of trials with a Wilcoxon
rank-sum test, as the paper does. The suture study (Table III) gives every participant
both controllers, so the novices' figures are paired and tested with the Wilcoxon
signed-rank test (`scipy.stats.wilcoxon`, two-sided), again as in the paper. With 7
pairs its exact two-sided p cannot go below 2/2^7 = 0.0156, so the paper's p < 0.001
for throw time must come from more pairs: the per-throw pairs (7 x 4) are tested too.
Effect sizes: the relative change of the means and, for signed-rank, the matched-pairs
rank-biserial correlation (W+ - W-) / (W+ + W-), negative when C-IAC is lower; each with a
95 % bootstrap interval under "effects" (see `effects`).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from scipy import stats

from controller.surgeme import Surgeme
from harness.study.effects import group_effects, paired_effects
from harness.study.paper import TABLE_III_ROWS

CONTROLLERS = ("traditional", "ciac")
SKILLS = ("novice", "intermediate", "expert")
#: Table III surgeme-time rows and the surgeme each one sums.
SURGEME_ROWS = {"positioning_time_s": Surgeme.POSITIONING.label, "push_time_s": Surgeme.PUSH.label,
                "pull_time_s": Surgeme.PULL.label, "hand_off_time_s": Surgeme.HAND_OFF.label}


def _finite(values: Iterable[float | None]) -> np.ndarray:
    arr = np.array([np.nan if v is None else v for v in values], dtype=float)
    return arr[np.isfinite(arr)]


def describe(values: Iterable[float | None]) -> dict[str, Any]:
    """n, mean and sample std (ddof 1; None below 2 values) of the finite values."""
    arr = _finite(values)
    return {"n": int(arr.size), "mean": float(arr.mean()) if arr.size else None,
            "std": float(arr.std(ddof=1)) if arr.size > 1 else None}


def relative_change(before: float | None, after: float | None) -> float | None:
    """(after - before) / before, None where undefined."""
    if before is None or after is None or before == 0:
        return None
    return (after - before) / before


def signed_rank(before: Sequence[float | None], after: Sequence[float | None]) -> dict[str, Any]:
    """Two-sided Wilcoxon signed-rank test of paired values (pairs with a missing side dropped)."""
    kept_before, kept_after = _complete(before, after)
    diff = np.array(kept_after, dtype=float) - np.array(kept_before, dtype=float)
    out: dict[str, Any] = {"test": "wilcoxon signed-rank", "pairs": len(diff), "statistic": None,
                           "p_value": None, "rank_biserial": None,
                           "median_difference": float(np.median(diff)) if len(diff) else None}
    nonzero = diff[diff != 0]
    if nonzero.size == 0:
        out["note"] = "no non-zero paired difference" if len(diff) else "no pairs"
        return out
    ranks = stats.rankdata(np.abs(nonzero))
    w_plus, w_minus = float(ranks[nonzero > 0].sum()), float(ranks[nonzero < 0].sum())
    test = stats.wilcoxon(diff, zero_method="wilcox", alternative="two-sided")
    out.update(statistic=float(test.statistic), p_value=float(test.pvalue),
               rank_biserial=(w_plus - w_minus) / (w_plus + w_minus))
    return out


def rank_sum(first: Sequence[float], second: Sequence[float]) -> dict[str, Any] | None:
    """Two-sided Wilcoxon rank-sum test of two independent samples (z > 0: first larger)."""
    a, b = _finite(first), _finite(second)
    if not a.size or not b.size:
        return None
    test = stats.ranksums(a, b)
    return {"test": "wilcoxon rank-sum", "n": [int(a.size), int(b.size)],
            "statistic": float(test.statistic), "p_value": float(test.pvalue)}


# --- target reaching (Table II) -------------------------------------------------------------

def _times(rows: list[dict], key: str) -> np.ndarray:
    return np.array([[np.nan if t is None else t for t in r[key]] for r in rows], dtype=float)


#: the reaching study's effects: summary key -> (times of a run, label)
REACHING_EFFECTS = {"total": ("trial_times_s", "reach + insert time"), "reach": ("reach_times_s", "reach time")}


def reaching_trials(runs: list[dict], key: str) -> dict[str, np.ndarray]:
    """Per controller, one row of `key` times (NaN for a failed entry point) per participant."""
    return {c: _times([r for r in runs if r["controller"] == c], key) for c in CONTROLLERS}


def summarise_reaching(runs: list[dict]) -> dict[str, Any]:
    """Per controller: mean and std of trial and reach times (per entry point and overall),
    a rank-sum test between the controllers for each, and the effects with their intervals."""
    out: dict[str, Any] = {"controllers": {}}
    pooled: dict[str, dict[str, np.ndarray]] = {"trial_times_s": {}, "reach_times_s": {}}
    for controller in CONTROLLERS:
        rows = [r for r in runs if r["controller"] == controller]
        row: dict[str, Any] = {"participants": len(rows), "completed": sum(r["completed"] for r in rows),
                               "success_rate": float(np.mean([s for r in rows for s in r["success"]]))}
        for key, name in (("trial_times_s", "total"), ("reach_times_s", "reach")):
            times = _times(rows, key)
            flat = times[np.isfinite(times)]
            pooled[key][controller] = flat
            per_entry = [describe(times[:, i]) for i in range(times.shape[1])] if times.size else []
            row[f"{name}_per_entry_mean_s"] = [d["mean"] for d in per_entry]
            row[f"{name}_per_entry_std_s"] = [d["std"] for d in per_entry]
            d = describe(flat)
            row[f"{name}_mean_s"], row[f"{name}_std_s"] = d["mean"], d["std"]
        out["controllers"][controller] = row
    for key, name in (("trial_times_s", "ranksum"), ("reach_times_s", "ranksum_reach")):
        test = rank_sum(pooled[key]["traditional"], pooled[key]["ciac"])
        if test is not None:
            out[name] = test
    out["effects"] = {name: group_effects(*(reaching_trials(runs, key)[c] for c in CONTROLLERS))
                      for name, (key, _) in REACHING_EFFECTS.items()}
    return out


# --- four-throw suture (Table III) ----------------------------------------------------------

def participant_metrics(run: dict) -> dict[str, float | None]:
    """One run's Table III figures. Surgeme times are per completed throw (the paper's rows
    sum to about its throw time); the total time only counts if the suture was completed."""
    throws = run["throws_completed"]
    surgeme = run["surgeme_times_s"]
    perp = run.get("push_perpendicularity_deg") or {}
    accuracy = run.get("online_accuracy")
    out: dict[str, float | None] = {
        "push_perpendicularity_deg": perp.get("mean"),
        "online_accuracy_pct": None if accuracy is None else 100.0 * accuracy,
        "throw_time_s": float(np.mean(run["throw_times_s"])) if run["throw_times_s"] else None,
        "total_time_s": run["total_time_s"] if run["completed"] else None,
    }
    for key, name in SURGEME_ROWS.items():
        out[key] = surgeme.get(name, 0.0) / throws if throws else None
    return out


#: the Table III rows the novices' paired tests cover (accuracy has no traditional side)
NOVICE_ROWS = tuple(row for row in TABLE_III_ROWS if row != "online_accuracy_pct")


def _novices(metrics: list[dict]) -> tuple[dict[str, dict[str, dict]], list[str]]:
    by_participant: dict[str, dict[str, dict]] = {}
    for m in metrics:
        if m["skill"] == "novice":
            by_participant.setdefault(m["participant"], {})[m["controller"]] = m
    return by_participant, [p for p in sorted(by_participant) if all(c in by_participant[p] for c in CONTROLLERS)]


def _with_metrics(runs: list[dict]) -> list[dict]:
    return [{**r, "metrics": participant_metrics(r)} for r in runs]


def _pairs(by_participant: dict[str, dict[str, dict]],
           paired: list[str]) -> dict[str, tuple[list[float | None], list[float | None]]]:
    return {row: tuple([by_participant[p][c]["metrics"][row] for p in paired] for c in CONTROLLERS)
            for row in NOVICE_ROWS}


def novice_pairs(runs: list[dict]) -> dict[str, tuple[list[float | None], list[float | None]]]:
    """Per Table III row, the novices' (traditional, C-IAC) values, paired by participant."""
    return _pairs(*_novices(_with_metrics(runs)))


def _complete(before: Sequence[float | None], after: Sequence[float | None]) -> tuple[list[float], list[float]]:
    """The pairs with both values finite."""
    kept = [(b, a) for b, a in zip(before, after, strict=True)
            if b is not None and a is not None and math.isfinite(b) and math.isfinite(a)]
    return [b for b, _ in kept], [a for _, a in kept]


def summarise_suture(runs: list[dict]) -> dict[str, Any]:
    """Per skill and controller the mean and std of each Table III row over participants, the
    novices' signed-rank test per row (paired by participant) and on per-throw throw times, and
    the novices' effects with their intervals."""
    metrics = _with_metrics(runs)
    groups: dict[str, Any] = {}
    for skill in SKILLS:
        group = {c: [m for m in metrics if m["skill"] == skill and m["controller"] == c] for c in CONTROLLERS}
        if not any(group.values()):
            continue
        groups[skill] = {c: {"participants": len(rows), "completed": sum(bool(r["completed"]) for r in rows),
                             **{row: describe(r["metrics"][row] for r in rows) for row in TABLE_III_ROWS}}
                         for c, rows in group.items()}
    by_participant, paired = _novices(metrics)
    pairs = _pairs(by_participant, paired)
    tests = {row: signed_rank(*pairs[row]) for row in NOVICE_ROWS}
    before, after = [], []
    for p in paired:
        trad, ciac = by_participant[p]["traditional"]["throw_times_s"], by_participant[p]["ciac"]["throw_times_s"]
        before.extend(trad[:len(ciac)])
        after.extend(ciac[:len(trad)])
    effects = {row: paired_effects(*_complete(*pairs[row])) for row in NOVICE_ROWS}
    return {"groups": groups, "novice_tests": tests, "novice_throw_pairs_test": signed_rank(before, after),
            "novice_effects": effects, "paired_novices": paired,
            "participants": [{k: m[k] for k in ("participant", "skill", "seed", "controller", "completed",
                                                 "throws_completed")} | {"metrics": m["metrics"]}
                             for m in metrics]}
