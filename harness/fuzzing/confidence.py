"""Property-based fuzzing of C-IAC's confidence and paradigm blend.

Each property is a plain function of drawn values; `property_tests(stats, settings)`
wraps them with hypothesis. The state machine over the whole blender is in
`harness.fuzzing.ciac_machine`. `ciac-harness fuzz confidence` runs both with a large
budget, tests/properties with a small one.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.confidence import BetaConfidence, LinearRampConfidence
from controller.paradigms import MASKS, TaskGeometry, blend, robot_target
from controller.surgeme import Surgeme


@dataclass
class FuzzStats:
    """What a fuzzing run tried: examples per property, rule counts, lambda seen, outcomes."""

    examples: Counter = field(default_factory=Counter)
    rules: Counter = field(default_factory=Counter)
    flags: Counter = field(default_factory=Counter)
    ticks: int = 0
    lam_min: float = math.inf
    lam_max: float = -math.inf
    max_j: int = 0
    done_runs: int = 0

    def saw(self, lam: float) -> None:
        self.lam_min, self.lam_max = min(self.lam_min, lam), max(self.lam_max, lam)


# -- strategies ----------------------------------------------------------------------------
unit = st.floats(0.0, 1.0)
beta_params = st.fixed_dictionaries(
    {
        "window": st.integers(1, 120),
        "w1": st.floats(0.01, 50.0),
        "w0": st.floats(0.01, 50.0),
        "alpha0": st.floats(0.01, 50.0),
        "beta0": st.floats(0.01, 50.0),
        "lam_max": unit,
        "rescale": st.booleans(),
    }
)
frames = st.lists(st.tuples(st.booleans(), st.booleans()), max_size=300)
coord = st.floats(-0.2, 0.2)
point = st.tuples(coord, coord, coord)
GEOMETRY = TaskGeometry(np.array([[0.01 * k, 0.0, 0.0] for k in range(1, 5)]), 0.004, 0.015, 0.02)


def _mu(a: float, b: float) -> float:
    return a / (a + b)


# -- properties of the confidence ----------------------------------------------------------
def prop_lambda_in_range(stats: FuzzStats, params: dict, seen: list[tuple[bool, bool]]) -> None:
    """In range after every frame, and equal to the Beta mean of the last n frames, mapped."""
    conf = BetaConfidence(**params)
    n, a0, b0, w1, w0, top = (params[key] for key in ("window", "alpha0", "beta0", "w1", "w0", "lam_max"))
    mu_floor, mu_top = _mu(a0, b0 + n * w0), _mu(a0 + n * w1, b0)
    for k, (kd, ch) in enumerate(seen):
        lam = conf.update(kd, ch)
        stats.saw(lam)
        assert math.isfinite(lam) and 0.0 <= lam <= conf.lam_max, lam
        assert conf.floor <= lam <= conf.ceiling and lam == conf.value
        recent = [a or b for a, b in seen[max(0, k + 1 - n) : k + 1]]
        hits = sum(recent)
        mu = _mu(a0 + w1 * hits, b0 + w0 * (len(recent) - hits))
        expected = top * (mu - mu_floor) / (mu_top - mu_floor) if params["rescale"] else top * mu
        assert math.isclose(lam, expected, rel_tol=1e-9, abs_tol=1e-12), (lam, expected)


def prop_hit_never_lowers(stats: FuzzStats, params: dict, hits: list[bool], index: int) -> None:
    misses = [i for i, h in enumerate(hits) if not h]
    if not misses:
        return
    better = list(hits)
    better[misses[index % len(misses)]] = True
    a, b = BetaConfidence(**params), BetaConfidence(**params)
    for worse_hit, better_hit in zip(hits, better):
        lam_worse, lam_better = a.update(worse_hit, False), b.update(better_hit, False)
        stats.saw(lam_better)
        assert lam_better >= lam_worse, (lam_better, lam_worse)


def prop_hits_closed_form(stats: FuzzStats, params: dict, seen: list[tuple[bool, bool]], k: int) -> None:
    conf = BetaConfidence(**params)
    n, a0, b0, w1, w0, top = (params[key] for key in ("window", "alpha0", "beta0", "w1", "w0", "lam_max"))
    mu_floor, mu_top = _mu(a0, b0 + n * w0), _mu(a0 + n * w1, b0)
    for _ in range(k):  # from a fresh (empty) window
        conf.update(True, False)
    mu_k = _mu(a0 + min(k, n) * w1, b0)
    expected = top * (mu_k - mu_floor) / (mu_top - mu_floor) if params["rescale"] else top * mu_k
    assert math.isclose(conf.value, expected, rel_tol=1e-9, abs_tol=1e-12), (conf.value, expected)
    assert conf.value == conf.after_hits(k)
    for kd, ch in seen:  # from any history, n hits in a row reach the ceiling
        conf.update(kd, ch)
    for _ in range(n):
        lam = conf.update(False, True)
    stats.saw(lam)
    ceiling = top if params["rescale"] else top * mu_top
    assert math.isclose(lam, ceiling, rel_tol=1e-9, abs_tol=1e-12) and lam == conf.ceiling, (lam, ceiling)


def prop_floor_within_window(stats: FuzzStats, params: dict, seen: list[tuple[bool, bool]]) -> None:
    conf = BetaConfidence(**params)
    for kd, ch in seen:
        conf.update(kd, ch)
    before = conf.value
    for _ in range(conf.frames_to_floor):
        lam = conf.update(False, False)
        assert lam <= before, (lam, before)
        before = lam
    stats.saw(lam)
    n, a0, b0, w0, top = (params[key] for key in ("window", "alpha0", "beta0", "w0", "lam_max"))
    floor = 0.0 if params["rescale"] else top * _mu(a0, b0 + n * w0)
    assert lam == conf.floor and math.isclose(lam, floor, rel_tol=1e-9, abs_tol=1e-12), (lam, floor)


def prop_ramp(stats: FuzzStats, duration: float, top: float, times: list[float]) -> None:
    ramp = LinearRampConfidence(duration, top, start=0.0)
    previous = 0.0
    for t in sorted(times):
        lam = ramp.value_at(t)
        stats.saw(lam)
        assert 0.0 <= lam <= top and lam >= previous, (t, lam, previous)
        previous = lam
    assert ramp.value_at(duration) == top and ramp.value_at(0.0) == 0.0


# -- properties of the blend ---------------------------------------------------------------
def prop_masked_axes_follow_human(stats: FuzzStats, paradigm: Surgeme, tau_h: tuple, lam: float, j: int) -> None:
    tau_r, mask = robot_target(paradigm, tau_h, j, GEOMETRY, hold=(tau_h[1] * 0.5, 0.02))
    tau = blend(tau_r, tau_h, [lam * m for m in mask])
    stats.saw(lam)
    for i in range(3):
        lo, hi = min(tau_r[i], tau_h[i]), max(tau_r[i], tau_h[i])
        assert lo <= tau[i] <= hi, (i, tau, tau_r, tau_h)
        if mask[i] == 0.0 or lam == 0.0:
            assert tau[i] == tau_h[i], (i, tau, tau_h)
    assert mask == MASKS[paradigm]


def prop_push_promise(stats: FuzzStats, x_j: float, d: float, lam: float, yz: tuple[float, float]) -> None:
    geometry = TaskGeometry(np.array([[x_j, 0.0, 0.0]]), 0.0, 0.0, 0.0)
    tau_h = (x_j + d, *yz)
    tau_r, mask = robot_target(Surgeme.PUSH, tau_h, 1, geometry)
    tau = blend(tau_r, tau_h, [lam * m for m in mask])
    stats.saw(lam)
    drift = tau_h[0] - x_j  # the drift as floats represent it
    assert abs((tau[0] - x_j) - (1.0 - lam) * drift) <= 1e-12 * (abs(x_j) + abs(d) + 1e-9)
    assert tau[1] == tau_h[1] and tau[2] == tau_h[2]


PROPERTIES: dict[str, tuple[Callable[..., None], dict[str, Any]]] = {
    "lambda_in_range": (prop_lambda_in_range, {"params": beta_params, "seen": frames}),
    "hit_never_lowers": (
        prop_hit_never_lowers,
        {"params": beta_params, "hits": st.lists(st.booleans(), max_size=300), "index": st.integers(0, 10**6)},
    ),
    "hits_closed_form": (prop_hits_closed_form, {"params": beta_params, "seen": frames, "k": st.integers(0, 300)}),
    "floor_within_window": (prop_floor_within_window, {"params": beta_params, "seen": frames}),
    "linear_ramp": (
        prop_ramp,
        {"duration": st.floats(0.01, 100.0), "top": unit, "times": st.lists(st.floats(-10.0, 200.0), max_size=50)},
    ),
    "masked_axes_follow_human": (
        prop_masked_axes_follow_human,
        {"paradigm": st.sampled_from(list(Surgeme)), "tau_h": point, "lam": unit, "j": st.integers(1, 4)},
    ),
    "push_promise": (
        prop_push_promise,
        {"x_j": coord, "d": st.floats(-0.05, 0.05), "lam": unit, "yz": st.tuples(coord, coord)},
    ),
}


def property_tests(stats: FuzzStats, budget: settings) -> dict[str, Callable[[], None]]:
    """Each property as a zero-argument hypothesis test under `budget`, counting its examples."""

    def wrap(name: str, prop: Callable[..., None], strategies: dict[str, Any]) -> Callable[[], None]:
        def body(**drawn: Any) -> None:
            stats.examples[name] += 1
            prop(stats, **drawn)

        return settings(budget)(given(**strategies)(body))

    return {name: wrap(name, prop, strategies) for name, (prop, strategies) in PROPERTIES.items()}
