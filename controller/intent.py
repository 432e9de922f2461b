"""The Intention Assimilation Controller's estimate of the human target tau_h.

IAC (Takagi et al. 2020; paper, section "Intention Assimilation Controller") models the
operator as a spring-damper pulling the interaction point x toward a target tau:

    u_h = -L1 (x - tau) - L2 xdot          (per Cartesian axis, L1, L2 diagonal)

so every tick gives a direct, noisy reading of the target,

    z = x + (u_h + L2 xdot) / L1,

and a Kalman filter (filterpy's `KalmanFilter`) smooths it. The state is, per axis, the
target and its rate, ordered (tau_x, rate_x, tau_y, rate_y, tau_z, rate_z); the target
moves as a constant-velocity process driven by white acceleration noise of spectral
density q (m^2/s^3), and z has variance r (m^2). The estimate handed out is the filter's
prediction `lead` seconds ahead, tau + lead * rate: the human's input reaches the robot
through the teleoperation delay, and the rate state lets the estimate make up for it.

Which signals are u_h, x and xdot in teleoperation is the caller's choice; `ciac.py`
documents the one C-IAC makes and why (x, xdot: the operator's hand, i.e. the delayed master
mapped into the task frame; u_h: the force on the master handle, minus any rendered
master-slave coupling force, zero when none is rendered).

Two implementations of the same filter: `backend="filterpy"` (the reference) and
`backend="scalar"`, the same equations written out per axis in plain floats (the model is
decoupled per axis, so the 6-state filter is three independent 2-state ones; the tests hold
the two to 1e-9 m of each other). `update` (or `step`, for inputs the caller has already
checked) is called once per control period `dt`.

The model is linear and time-invariant, so the covariance P and the gain K do not depend
on the readings: from a reset they converge, and within about 50 ticks (150 for r = 1e-6)
they stop changing bit for bit. From the tick after the posterior P came out equal to the
one before, the filter is in steady state, and the filterpy backend then applies the
steady-state equations of filterpy's `predict_steadystate` and `update_steadystate`,
x = F x and x = x + K (z - H x), with the K filterpy converged to (the use filterpy's
docstring gives them: run the full filter until K converges, then keep it). They are
written out per axis in plain floats, since F, H and K are block-diagonal per axis (K's
cross-axis entries come out exactly 0.0): filterpy's pair costs six small numpy products
and copies, 36 us a tick at wall clock against emulate and over 90 us in the slowest 1 %
of ticks (issue 12), for four multiply-adds an axis. The states are the full filter's bit
for bit (tests/test_intent.py steps a plain KalmanFilter alongside); a reset returns to
full steps.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

Backend = Literal["filterpy", "scalar"]


def _axes(name: str, value: float | np.ndarray, positive: bool) -> np.ndarray:
    """A per-axis gain: a scalar for all three axes or a (3,) array, finite (and > 0)."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or (positive and not np.all(arr > 0)) or np.any(arr < 0):
        need = "> 0" if positive else ">= 0"
        raise ValueError(f"{name} must be finite and {need} on every axis, got {value!r}")
    return arr


def _vec3(name: str, value: np.ndarray) -> list[float]:
    """The three components as floats (plain floats: numpy calls on 3-vectors cost more)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {arr.shape}")
    values = arr.tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"{name} must be finite, got {values}")
    return values


class IntentEstimator:
    """Kalman estimate of the human target from u_h, x and xdot (one `update` per tick)."""

    def __init__(
        self,
        L1: float | np.ndarray,
        L2: float | np.ndarray,
        dt: float,
        q: float,
        r: float,
        lead: float = 0.0,
        p0: float = 1e-4,
        backend: Backend = "filterpy",
    ) -> None:
        self.L1 = _axes("L1", L1, positive=True)
        self.L2 = _axes("L2", L2, positive=False)
        self._l1, self._l2 = self.L1.tolist(), self.L2.tolist()
        for name, value in (("dt", dt), ("q", q), ("r", r), ("p0", p0)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(lead) and lead >= 0):
            raise ValueError(f"lead must be a finite time >= 0 s, got {lead!r}")
        if backend not in ("filterpy", "scalar"):
            raise ValueError(f"backend must be 'filterpy' or 'scalar', got {backend!r}")
        self.dt, self.q, self.r, self.lead, self.p0 = float(dt), float(q), float(r), float(lead), float(p0)
        self.backend: Backend = backend
        # Discrete constant-velocity model of one axis, and its process noise.
        self._q2 = Q_continuous_white_noise(dim=2, dt=self.dt, spectral_density=self.q)
        self._q_axis = (float(self._q2[0, 0]), float(self._q2[0, 1]), float(self._q2[1, 1]))
        self._kf: KalmanFilter | None = None
        if backend == "filterpy":
            kf = KalmanFilter(dim_x=6, dim_z=3)
            f2 = np.array([[1.0, self.dt], [0.0, 1.0]])
            kf.F = np.kron(np.eye(3), f2)
            kf.H = np.kron(np.eye(3), np.array([[1.0, 0.0]]))
            kf.Q = np.kron(np.eye(3), self._q2)
            kf.R = np.eye(3) * self.r
            self._kf = kf
            self._z = np.empty((3, 1))  # the reading handed to filterpy, filled in place
        self.reset(np.zeros(3))

    def measurement(self, u_h: np.ndarray, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """The target the interaction model reads off one tick: x + (u_h + L2 xdot) / L1."""
        return np.array(self._reading(_vec3("u_h", u_h), _vec3("x", x), _vec3("xdot", xdot)))

    def _reading(self, u_h: Sequence[float], x: Sequence[float], xdot: Sequence[float]) -> list[float]:
        l1, l2 = self._l1, self._l2
        return [x[0] + (u_h[0] + l2[0] * xdot[0]) / l1[0], x[1] + (u_h[1] + l2[1] * xdot[1]) / l1[1],
                x[2] + (u_h[2] + l2[2] * xdot[2]) / l1[2]]

    def reset(self, x: np.ndarray) -> None:
        """Start over believing the target is at x and still (covariance p0 * I)."""
        x = _vec3("x", x)
        if self._kf is not None:
            self._kf.x = np.zeros((6, 1))
            self._kf.x[0::2, 0] = x
            self._kf.P = np.eye(6) * self.p0
            self._x: list[float] | None = None  # the state in floats once steady (kf.x is left behind)
        else:
            self._tau = x
            self._rate = [0.0, 0.0, 0.0]
            self._p = [[self.p0, 0.0, self.p0] for _ in range(3)]  # p11, p12, p22 per axis

    def update(self, u_h: np.ndarray, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """One tick: predict by dt, correct with the model's reading; return tau_hat (3,).

        Non-finite inputs are refused with ValueError (the filter is left unchanged):
        the caller decides what to command instead.
        """
        return np.array(self.step(_vec3("u_h", u_h), _vec3("x", x), _vec3("xdot", xdot)))

    def step(self, u_h: Sequence[float], x: Sequence[float], xdot: Sequence[float]) -> list[float]:
        """`update` for inputs the caller has already checked (three finite floats each), as floats.

        The C-IAC tick validates its inputs once; converting them again here cost more than
        the scalar filter itself.
        """
        z = self._reading(u_h, x, xdot)
        lead = self.lead
        kf = self._kf
        if kf is None:
            self._scalar_step(z)
            tau, rate = self._tau, self._rate
            return [tau[0] + lead * rate[0], tau[1] + lead * rate[1], tau[2] + lead * rate[2]]
        s = self._x
        if s is not None:
            self._steady_step(s, z)
        else:
            column = self._z
            column[0, 0], column[1, 0], column[2, 0] = z
            before = kf.P  # filterpy rebinds P to new arrays, so this stays the last posterior
            kf.predict()
            kf.update(column)
            s = kf.x.ravel().tolist()  # tau_x, rate_x, tau_y, rate_y, tau_z, rate_z
            if np.array_equal(kf.P, before):
                K = kf.K
                self._gain = [(float(K[2 * i, i]), float(K[2 * i + 1, i])) for i in range(3)]
                self._x = s
        return [s[0] + lead * s[1], s[2] + lead * s[3], s[4] + lead * s[5]]

    def _steady_step(self, s: list[float], z: list[float]) -> None:
        """x = F x, then x = x + K (z - H x), per axis and in place: what filterpy's steady-state
        pair computes, the same roundings (the products with F's, H's and K's zeros add
        exact zeros)."""
        dt = self.dt
        for i, (k_tau, k_rate) in enumerate(self._gain):
            rate = s[2 * i + 1]
            tau = s[2 * i] + dt * rate
            innovation = z[i] - tau
            s[2 * i] = tau + k_tau * innovation
            s[2 * i + 1] = rate + k_rate * innovation

    def _scalar_step(self, z: list[float]) -> None:
        dt, r = self.dt, self.r
        q11, q12, q22 = self._q_axis
        for i in range(3):
            p11, p12, p22 = self._p[i]
            tau = self._tau[i] + dt * self._rate[i]
            p11 = p11 + 2.0 * dt * p12 + dt * dt * p22 + q11
            p12 = p12 + dt * p22 + q12
            p22 = p22 + q22
            s = p11 + r
            k1, k2 = p11 / s, p12 / s
            innovation = z[i] - tau
            self._tau[i] = tau + k1 * innovation
            self._rate[i] += k2 * innovation
            self._p[i] = [(1.0 - k1) * p11, (1.0 - k1) * p12, p22 - k2 * p12]

    @property
    def steady(self) -> bool:
        """True once the filterpy backend steps with its converged gain (always False for scalar)."""
        return self._kf is not None and self._x is not None

    @property
    def state(self) -> np.ndarray:
        """The filter's state (tau_x, rate_x, tau_y, rate_y, tau_z, rate_z), shape (6,)."""
        if self._kf is None:
            return np.array([v for pair in zip(self._tau, self._rate) for v in pair])
        return np.array(self._x) if self._x is not None else self._kf.x.ravel().copy()

    @property
    def target(self) -> np.ndarray:
        """The filtered target now (no lead)."""
        return self.state[0::2]

    @property
    def rate(self) -> np.ndarray:
        """The filtered target rate (m/s)."""
        return self.state[1::2]

    @property
    def estimate(self) -> np.ndarray:
        """tau_hat: the target predicted `lead` seconds ahead, target + lead * rate."""
        return self.target + self.lead * self.rate
