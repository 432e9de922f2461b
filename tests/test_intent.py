"""IntentEstimator: the filterpy reference, the scalar form, the model, the lead, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from controller.intent import IntentEstimator
from harness.benchmarks.intent import FRACTIONS, run_benchmark


def test_reference_really_is_a_filterpy_kalman_filter() -> None:
    est = IntentEstimator(100.0, 15.0, 1e-3, 1.0, 1e-8)
    assert isinstance(est._kf, KalmanFilter) and est._kf.dim_x == 6 and est._kf.dim_z == 3


def test_scalar_form_equals_filterpy() -> None:
    rng = np.random.default_rng(3)
    a = IntentEstimator([100.0, 80.0, 120.0], [15.0, 5.0, 0.0], 1e-3, 2.0, 1e-8, lead=0.05)
    b = IntentEstimator([100.0, 80.0, 120.0], [15.0, 5.0, 0.0], 1e-3, 2.0, 1e-8, lead=0.05, backend="scalar")
    start = rng.normal(size=3) * 0.01
    a.reset(start)
    b.reset(start)
    worst = 0.0
    for _ in range(3000):
        u, x, v = rng.normal(size=3), rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1
        worst = max(worst, float(np.abs(a.update(u, x, v) - b.update(u, x, v)).max()))
    assert worst < 1e-9
    assert np.allclose(a.rate, b.rate, atol=1e-9) and np.allclose(a.target, b.target, atol=1e-12)


def test_filterpy_backend_equals_full_filterpy_steps_bit_for_bit() -> None:
    """The steady-state steps (after P stops changing) give the plain filter's states exactly,
    through resets, which return to full steps."""
    rng = np.random.default_rng(5)
    L1, L2, dt, q, r, lead = np.array([100.0, 80.0, 120.0]), np.array([15.0, 5.0, 0.0]), 1e-3, 2.0, 1e-8, 0.05
    est = IntentEstimator(L1, L2, dt, q, r, lead=lead)
    plain = KalmanFilter(dim_x=6, dim_z=3)
    plain.F, plain.H = est._kf.F.copy(), est._kf.H.copy()
    plain.Q, plain.R = est._kf.Q.copy(), est._kf.R.copy()
    steady_ticks = 0
    for episode in range(3):
        start = rng.normal(size=3) * 0.01
        est.reset(start)
        plain.x, plain.P = np.zeros((6, 1)), np.eye(6) * est.p0
        plain.x[0::2, 0] = start
        assert not est.steady
        for _ in range(400 + 300 * episode):
            u, x, v = rng.normal(size=3), rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1
            got = est.step(u.tolist(), x.tolist(), v.tolist()) if episode % 2 else est.update(u, x, v).tolist()
            plain.predict()
            plain.update((x + (u + L2 * v) / L1).reshape(3, 1))
            assert np.array_equal(est.state, plain.x.ravel())
            assert got == (plain.x[0::2, 0] + lead * plain.x[1::2, 0]).tolist()
            steady_ticks += est.steady
        assert est.steady  # converged within each episode
    assert steady_ticks > 1000


def test_measurement_inverts_the_interaction_model() -> None:
    L1, L2 = np.array([100.0, 50.0, 200.0]), np.array([10.0, 0.0, 20.0])
    est = IntentEstimator(L1, L2, 1e-3, 1.0, 1e-8)
    tau, x, xdot = np.array([0.01, -0.02, 0.03]), np.array([0.0, 0.01, 0.02]), np.array([0.1, -0.2, 0.05])
    u_h = -L1 * (x - tau) - L2 * xdot
    assert np.allclose(est.measurement(u_h, x, xdot), tau, atol=1e-15)


@pytest.mark.parametrize("backend", ["filterpy", "scalar"])
def test_still_hand_settles_on_the_model_target(backend: str) -> None:
    est = IntentEstimator(100.0, 15.0, 1e-3, 1.0, 1e-8, lead=0.05, backend=backend)
    est.reset(np.zeros(3))
    x, u_h = np.array([0.02, -0.01, 0.005]), np.array([0.5, 0.0, -0.2])
    for _ in range(2000):
        tau = est.update(u_h, x, np.zeros(3))
    assert np.allclose(tau, x + u_h / 100.0, atol=1e-9)
    assert np.allclose(est.rate, 0.0, atol=1e-6)


def test_lead_extrapolates_a_steady_motion() -> None:
    est = IntentEstimator(100.0, 0.0, 1e-3, 1.0, 1e-8, lead=0.05, backend="scalar")
    est.reset(np.zeros(3))
    v = np.array([0.02, 0.0, -0.01])
    for k in range(1, 3001):
        tau = est.update(np.zeros(3), v * k * 1e-3, v)
    assert np.allclose(est.rate, v, atol=1e-6)
    assert np.allclose(tau, v * 3.0 + 0.05 * v, atol=1e-6)  # 50 ms ahead of the hand


def test_bad_input_is_refused_and_leaves_the_filter_unchanged() -> None:
    est = IntentEstimator(100.0, 15.0, 1e-3, 1.0, 1e-8)
    est.reset(np.array([0.01, 0.0, 0.0]))
    before = est.estimate
    with pytest.raises(ValueError, match="u_h must be finite"):
        est.update(np.array([math.nan, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="xdot must be a 3-vector"):
        est.update(np.zeros(3), np.zeros(3), np.zeros(2))
    assert np.array_equal(est.estimate, before)
    with pytest.raises(ValueError, match="L1"):
        IntentEstimator(0.0, 1.0, 1e-3, 1.0, 1e-8)
    with pytest.raises(ValueError, match="backend"):
        IntentEstimator(1.0, 1.0, 1e-3, 1.0, 1e-8, backend="numba")  # type: ignore[arg-type]


def test_estimate_is_nearer_the_target_than_the_delayed_master() -> None:
    result = run_benchmark(seed=7, repeats=1, backends=("scalar",))
    med = result["median_distance_m"]
    assert result["reaches"] == 16
    for f in FRACTIONS:
        assert med["estimate"][f] < 0.9 * med["master"][f], (f, med)
