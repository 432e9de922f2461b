"""A hypothesis state machine over C-IAC's whole blender, tick by tick.

`CiacMachine` drives a `CiacBlender` through marker events, surgeme changes, clutch,
link loss, a dying camera feed, the experimenter's button, bad inputs and time steps.
Its invariants: lambda finite and in [0, lam_max] (and at its floor once the camera has
been silent long enough), the target finite and inside the workspace, the paradigm
matching the (debounced) surgeme, j never decreasing and never past N.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    rule,
    run_state_machine_as_test,
)
from scipy.spatial.transform import Rotation

from controller.ciac import CiacBlender, CiacConfig
from controller.confidence import BetaConfidence
from controller.surgeme import Surgeme
from harness.fuzzing.confidence import FuzzStats, beta_params

MACHINE_CONFIG = CiacConfig(
    entry_points=tuple((0.01 * k, 0.0, 0.0) for k in range(1, 5)),
    workspace_lo=(-0.03, -0.03, -0.005),
    workspace_hi=(0.07, 0.03, 0.05),
    positioning_height=0.004,
    handoff_height=0.015,
    pull_height=0.02,
    dwell=0.05,
    mask_slew=0.1,
    intent_backend="scalar",  # equal to filterpy to 1e-9 (tests/test_intent.py), and cheaper a step
)
DT = MACHINE_CONFIG.dt
FRAME_TICKS = 33  # a camera frame every 33 ms during waits (30 Hz)
wide = st.tuples(*(st.floats(lo - 0.05, hi + 0.05) for lo, hi in zip(MACHINE_CONFIG.workspace_lo, MACHINE_CONFIG.workspace_hi)))
speed = st.tuples(*(st.floats(-0.2, 0.2) for _ in range(3)))
BAD = st.sampled_from([math.nan, math.inf, -math.inf])
# short windows, so that a run of 50 rules can reach the floor after the feed dies
machine_beta_params = beta_params.map(lambda p: {**p, "window": 1 + p["window"] % 12})


class CiacMachine(RuleBasedStateMachine):
    """Drives a CiacBlender tick by tick; `stats` is set by `machine_test` before a run."""

    stats = FuzzStats()

    @initialize(params=machine_beta_params, start=st.tuples(st.floats(0.0, 0.04), st.floats(-0.02, 0.02), st.floats(0.0, 0.03)))
    def start(self, params: dict, start: tuple) -> None:
        self.stats.examples["state_machine"] += 1
        self.confidence = BetaConfidence(**params)
        self.blender = CiacBlender(MACHINE_CONFIG, self.confidence)
        self.ticks = 0
        self.blender.reset(0.0, np.array(start))
        self.hand, self.velocity = np.array(start), np.zeros(3)
        self.tool = np.array(start)
        self.visible = (True, True)
        self.feed_dead = False
        self.last_frame = 0.0
        self.raw: Surgeme | None = None
        self.clutch = self.link_lost = self.pedal = False
        self.R_cmd: np.ndarray | None = None
        self.model_candidate: Surgeme | None = None
        self.model_since = -math.inf
        self.model_confirmed: Surgeme | None = None
        self.previous_j = 1
        self.record: dict | None = None
        self.previous_target = self.tool.copy()

    def _count(self, name: str) -> None:
        self.stats.rules[name] += 1

    def _tick(self, vision: tuple[bool, bool] | None = None, bad: str | None = None, value: float = 0.0) -> None:
        self.ticks += 1
        now = self.ticks * DT
        inputs = {"x_cmd": self.hand.copy(), "xdot_cmd": self.velocity.copy(), "x_tool": self.tool.copy(), "u_h": None}
        R_cmd = self.R_cmd
        if bad == "R_cmd":
            R_cmd = np.full((3, 3), value)
        elif bad is not None:
            inputs[bad] = np.array([value, 0.0, 0.0]) if bad != "u_h" else np.array([0.0, value, 0.0])
        out = self.blender.step(
            now,
            inputs["x_cmd"],
            inputs["xdot_cmd"],
            inputs["x_tool"],
            self.raw,
            u_h=inputs["u_h"],
            vision=vision,
            orientation_pedal=self.pedal,
            R_cmd=R_cmd,
            clutch=self.clutch,
            link_ok=not self.link_lost,
        )
        if self.raw != self.model_candidate:
            self.model_candidate, self.model_since = self.raw, now
        if self.raw is not None and now - self.model_since >= MACHINE_CONFIG.dwell:
            self.model_confirmed = self.raw
        if vision is not None:
            self.last_frame = now
        self.record = out.record
        self.stats.ticks += 1
        self.stats.saw(out.record["lambda"])
        self.stats.flags.update(out.record["flags"])
        self._check_tick(out)
        self.previous_target = out.target.copy()
        self.tool = out.target.copy()  # a PSM that tracks its target perfectly

    def _check_tick(self, out: Any) -> None:
        rec = out.record
        if self.clutch or self.link_lost:
            assert np.array_equal(out.target, self.previous_target), "clutch / link loss must hold the target"
        if rec["tau_h"] is not None:
            for i in range(3):
                r, h, w = rec["tau_r"][i], rec["tau_h_reindexed"][i], rec["lambda_axis"][i]
                assert min(r, h) <= out.target[i] <= max(r, h), (i, rec)
                if w == 0.0:
                    assert out.target[i] == h, (i, rec)
        if out.orientation is not None:
            R = out.orientation
            assert np.all(np.isfinite(R)) and np.allclose(R.T @ R, np.eye(3), atol=1e-9)

    @rule(kd=st.booleans(), ch=st.booleans())
    def camera_frame(self, kd: bool, ch: bool) -> None:
        self._count("camera_frame")
        self.visible = (kd, ch)
        self._tick(vision=(kd, ch))

    @rule()
    def camera_feed_toggle(self) -> None:
        self._count("camera_feed_toggle")
        self.feed_dead = not self.feed_dead

    @rule(surgeme=st.one_of(st.none(), st.sampled_from(list(Surgeme))))
    def surgeme_change(self, surgeme: Surgeme | None) -> None:
        self._count("surgeme_change")
        self.raw = surgeme

    @rule()
    def clutch_toggle(self) -> None:
        self._count("clutch_toggle")
        self.clutch = not self.clutch

    @rule()
    def link_toggle(self) -> None:
        self._count("link_toggle")
        self.link_lost = not self.link_lost

    @rule()
    def pedal_toggle(self) -> None:
        self._count("pedal_toggle")
        self.pedal = not self.pedal

    @rule(rotvec=st.one_of(st.none(), st.tuples(*(st.floats(-3.0, 3.0) for _ in range(3)))))
    def hand_rotation(self, rotvec: tuple | None) -> None:
        self._count("hand_rotation")
        self.R_cmd = None if rotvec is None else Rotation.from_rotvec(rotvec).as_matrix()

    @rule(position=wide, velocity=speed)
    def hand_move(self, position: tuple, velocity: tuple) -> None:
        self._count("hand_move")
        self.hand, self.velocity = np.array(position), np.array(velocity)

    @rule(which=st.sampled_from(["x_cmd", "xdot_cmd", "x_tool", "u_h", "R_cmd"]), value=BAD)
    def bad_input(self, which: str, value: float) -> None:
        self._count(f"bad_input:{which}")
        self._tick(bad=which, value=value)

    @rule()
    def experimenter_button(self) -> None:
        self._count("experimenter_button")
        self.blender.throws.advance()

    @rule(ticks=st.one_of(st.integers(1, 150), st.sampled_from([400, 800])))
    def time_steps(self, ticks: int) -> None:
        self._count("time_steps")
        for _ in range(ticks):
            self.hand = self.hand + self.velocity * DT
            frame = self.visible if self.ticks % FRAME_TICKS == 0 and not self.feed_dead else None
            self._tick(vision=frame)
            self.lambda_in_range()
            self.silent_camera_means_floor()
            self.target_in_workspace()
            self.paradigm_matches_surgeme()

    @invariant()
    def lambda_in_range(self) -> None:
        if self.record is None:
            return
        lam = self.record["lambda"]
        assert math.isfinite(lam) and 0.0 <= lam <= self.confidence.lam_max, lam
        assert all(0.0 <= w <= self.confidence.lam_max for w in self.record["lambda_axis"]), self.record

    @invariant()
    def silent_camera_means_floor(self) -> None:
        """With no frame for frame_timeout + (window - 1) * frame_period, lambda is at its floor."""
        if self.record is None:
            return
        c = MACHINE_CONFIG
        bound = c.frame_timeout + (self.confidence.window - 1) * c.frame_period + DT
        if self.record["t"] - self.last_frame >= bound:
            assert self.record["lambda"] == self.confidence.floor, (self.record, self.last_frame)

    @invariant()
    def target_in_workspace(self) -> None:
        if self.record is None:
            return
        target = self.record["target"]
        lo, hi = MACHINE_CONFIG.workspace_lo, MACHINE_CONFIG.workspace_hi
        assert all(math.isfinite(t) and lo[i] <= t <= hi[i] for i, t in enumerate(target)), target

    @invariant()
    def paradigm_matches_surgeme(self) -> None:
        if self.record is None:
            return
        expected = Surgeme.OTHER if self.record["done"] or self.model_confirmed is None else self.model_confirmed
        assert self.record["paradigm"] == expected, (self.record, self.model_confirmed)

    @invariant()
    def j_monotone_and_bounded(self) -> None:
        j = self.blender.throws.j
        assert self.previous_j <= j <= len(MACHINE_CONFIG.entry_points), (self.previous_j, j)
        self.previous_j = j
        self.stats.max_j = max(self.stats.max_j, j)

    def teardown(self) -> None:
        self.stats.done_runs += int(self.blender.throws.done)


def machine_test(stats: FuzzStats, budget: settings) -> Callable[[], None]:
    """The state machine as a zero-argument test under `budget`, counting into `stats`."""

    class Machine(CiacMachine):
        pass

    Machine.stats = stats

    def run() -> None:
        run_state_machine_as_test(Machine, settings=budget)

    return run
