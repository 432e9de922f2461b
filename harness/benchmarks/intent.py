"""Does the IAC estimate beat the delayed master on reaching? (`ciac-harness bench-intent`)

The operator's hand makes minimum-jerk reaches (distances 15 to 60 mm as in the paper's
target-reaching study, several durations, random directions and starts, seeded). The
controller sees the hand through the teleoperation link, 50 ms late by default, with
sensor noise on position and velocity, and runs the IntentEstimator with C-IAC's defaults
(CiacConfig: L1, L2, q, r, lead) on x = delayed hand, xdot = its velocity, u_h = 0 (no
coupling force rendered on the master, C-IAC's default; see controller/ciac.py).

At 25, 50 and 75 % of each movement (in the hand's own time: the controller has only the
hand of 50 ms before) it measures the distance to the reach's end point, the true target,
of the estimate tau_hat and of the delayed master position, and prints the medians over
reaches. Both filter backends see the same inputs: the distances are filterpy's (the
reference), the scalar form's largest deviation from it is given, and so are the median
wall times of one filter step of each, and of one whole CiacBlender.step in Push (per
backend, with the orientation pedal off and on). The command exits 1 if the estimate is not
nearer than the delayed master at all three points (an accuracy claim, not a timing).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from controller.ciac import CiacBlender, CiacConfig
from controller.confidence import LinearRampConfidence
from controller.intent import IntentEstimator
from controller.surgeme import Surgeme

DISTANCES = (0.015, 0.030, 0.045, 0.060)
DURATIONS = (0.8, 1.2, 1.6, 2.0)
FRACTIONS = (0.25, 0.50, 0.75)
REST_BEFORE, REST_AFTER = 0.3, 0.5  # s of stillness around each reach


def minimum_jerk(t: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Normalised position s(t) in [0, 1] and its rate (1/s) of a minimum-jerk movement."""
    s = np.clip(t / duration, 0.0, 1.0)
    moving = (t >= 0.0) & (t <= duration)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, np.where(moving, 30 * s**2 - 60 * s**3 + 30 * s**4, 0.0) / duration


def _defaults() -> dict[str, Any]:
    fields = CiacConfig.model_fields
    return {name: fields[name].default for name in ("dt", "L1", "L2", "q", "r", "lead")}


def run_benchmark(
    seed: int = 1,
    repeats: int = 3,
    delay: float = 0.05,
    position_noise: float = 2e-5,
    velocity_noise: float = 6e-4,
    backends: tuple[str, ...] = ("filterpy", "scalar"),
) -> dict[str, Any]:
    """Simulate the reaches; return medians (m), step times (s) and the backends' agreement."""
    p = _defaults()
    dt = p["dt"]
    rng = np.random.default_rng(seed)
    errors: dict[str, dict[float, list[float]]] = {"estimate": {f: [] for f in FRACTIONS}, "master": {f: [] for f in FRACTIONS}}
    step_times: dict[str, list[float]] = {b: [] for b in backends}
    disagreement = 0.0
    reaches = 0
    for _ in range(repeats):
        for distance in DISTANCES:
            for duration in DURATIONS:
                direction = rng.normal(size=3)
                direction /= np.linalg.norm(direction)
                start = rng.uniform(-0.02, 0.02, size=3)
                goal = start + distance * direction
                n = round((REST_BEFORE + duration + REST_AFTER) / dt)
                t = np.arange(1, n + 1) * dt
                s, rate = minimum_jerk(t - REST_BEFORE - delay, duration)  # the hand as the link delivers it
                master = start + np.outer(s, goal - start) + rng.normal(0.0, position_noise, (n, 3))
                master_vel = np.outer(rate, goal - start) + rng.normal(0.0, velocity_noise, (n, 3))
                marks = {round((REST_BEFORE + f * duration) / dt) - 1: f for f in FRACTIONS}
                estimates = {}
                for backend in backends:
                    est = IntentEstimator(p["L1"], p["L2"], dt, p["q"], p["r"], lead=p["lead"], backend=backend)
                    est.reset(start)
                    out = np.empty((n, 3))
                    zero = [0.0, 0.0, 0.0]
                    for k, (x, v) in enumerate(zip(master.tolist(), master_vel.tolist())):
                        t0 = time.perf_counter()
                        out[k] = est.update(zero, x, v)
                        step_times[backend].append(time.perf_counter() - t0)
                    estimates[backend] = out
                reference = estimates[backends[0]]
                for other in backends[1:]:
                    disagreement = max(disagreement, float(np.abs(estimates[other] - reference).max()))
                for k, f in marks.items():
                    errors["estimate"][f].append(float(np.linalg.norm(reference[k] - goal)))
                    errors["master"][f].append(float(np.linalg.norm(master[k] - goal)))
                reaches += 1
    medians = {kind: {f: float(np.median(v)) for f, v in per.items()} for kind, per in errors.items()}
    return {
        "reaches": reaches,
        "delay_s": delay,
        "estimator": {**p, "reference_backend": backends[0]},
        "median_distance_m": medians,
        "nearer": all(medians["estimate"][f] < medians["master"][f] for f in FRACTIONS),
        "step_median_s": {b: float(np.median(v)) for b, v in step_times.items()},
        "backend_max_difference_m": disagreement,
    }


def blender_step_times(ticks: int = 3000) -> dict[str, float]:
    """Median wall time (s) of one CiacBlender.step in Push, per backend, pedal off and on."""
    config = CiacConfig(
        entry_points=((0.015, 0.0, 0.0), (0.03, 0.0, 0.0)),
        workspace_lo=(-0.05, -0.05, -0.01),
        workspace_hi=(0.1, 0.05, 0.08),
        positioning_height=0.005,
        handoff_height=0.02,
        pull_height=0.02,
    )
    R_cmd = np.array([[0.0, 0.6, 0.8], [0.0, 0.8, -0.6], [-1.0, 0.0, 0.0]])
    times = {}
    for backend in ("filterpy", "scalar"):
        for pedal in (False, True):
            blender = CiacBlender(config.model_copy(update={"intent_backend": backend}), LinearRampConfidence(1.0))
            blender.reset(0.0, np.zeros(3))
            x_cmd, still, samples = np.array([0.017, 0.001, 0.004]), np.zeros(3), []
            for k in range(1, ticks + 1):
                t0 = time.perf_counter()
                blender.step(k * 1e-3, x_cmd, still, x_cmd, Surgeme.PUSH, orientation_pedal=pedal, R_cmd=R_cmd)
                samples.append(time.perf_counter() - t0)
            times[f"{backend}{', pedal' if pedal else ''}"] = float(np.median(samples))
    return times
