"""C-IAC per control tick: confidence, intent estimate, paradigm and throw sequence, blended.

Call `CiacBlender.reset(now, x_tool)` once (and again after a fault or a new trial), then
`step(...)` once per teleoperation tick (1 kHz), from `controller.update(now, period)`:

    out = blender.step(now, x_cmd, xdot_cmd, x_tool, surgeme,
                       vision=(keydot_seen, charuco_seen) or None,   # only on a new frame
                       orientation_pedal=..., R_cmd=..., clutch=..., link_ok=...)
    out.target       # (3,) blended tool-tip target, task frame, always finite, in the workspace
    out.orientation  # 3x3 target R_task_tool, or None: follow the operator's orientation
    out.record       # dict for the recorder (see `_record`)

All positions are in the task frame (m). `x_cmd` is the operator's commanded tool position
as teleoperation maps it (the delayed master, scaled, through the camera frame) and
`xdot_cmd` its velocity; `x_tool` the measured tool tip (it gives Pull its hold point);
`surgeme` the raw reading of the `SurgemeSource` (None when undecided); `u_h` the force on the
master handle (N, task frame; zero when omitted).

The IAC's signals (intent.py's u_h = -L1 (x - tau) - L2 xdot): x and xdot are the
operator's hand, x_cmd and xdot_cmd, where the operator's arm impedance (L1, L2) acts; u_h
is the force the operator applies to the master handle, which is minus the force the master
renders. In the paper's setup the masters render no coupling force, the hand moves freely
and u_h = 0 (the default): the reading is then z = x_cmd + (L2 / L1) xdot_cmd, ahead of the
delayed hand along its velocity, and the filter's `lead` adds rate * lead on top. If the
teleoperation renders a master-slave coupling F = K_c (x_tool - x_cmd), pass u_h = -F =
K_c (x_cmd - x_tool): IAC then reads holding the hand against the coupling as intent beyond
it (Takagi et al.'s point), at the price of a loop through the tool (keep K_c / L1 small).
Why the hand and not the tool as x: with the tool's position and velocity in the model,
the tool's motion feeds back into its own target (for K_c = L1 the reading becomes
z = x_cmd + (L2 / L1) xdot_tool, a positive velocity feedback that a stiff PSM servo makes
unstable), and for K_c != L1 a still operator's target settles off x_cmd, which breaks the
paradigms' promises (in Push the deviation from x_j is (1 - lambda) times the operator's
drift only if tau_h settles on x_cmd). With u_h = 0 the estimate settles exactly on a
still x_cmd, and no tool signal enters it.

Per tick, in order: a new frame updates the confidence; lambda = confidence.value_at(now);
the throw sequence debounces the surgeme and gives j and the paradigm; the estimator gives
tau_h (clipped into the workspace); the paradigm gives tau_r and the mask; the effective
mask slews toward the paradigm's mask in `mask_slew` s and tau_r moves toward the
paradigm's target at most `robot_speed` m/s, so that a paradigm switch or a new entry point
never makes the target jump; then tau = w tau_r + (1 - w) tau_h with w = lambda * mask
per axis. In steady state (mask and tau_r settled) this is exactly the paper's blend.

Hand-back without a motion (`reindex_on_handback`, on by default): when a paradigm hands
an axis back (its mask falls), the operator's share is
re-indexed on that axis, as a clutch re-indexes the master: an offset o_i is added to
tau_h so that the fall of the mask alone does not move the target, and the operator's
own motion moves it from there. Without it, Positioning's held height gives way to the
operator's in the first 0.25 s of Push; the operator, whose hand never had to be at that
height, then sees the needle drawn out of the tissue it was entering. The offset is
cleared whenever the filter restarts (clutch, link loss, bad input), and the steady
state is the paper's blend of tau_r with tau_h + o. With it off the blend is the paper's
bare one at every tick.

Degraded inputs: a camera silent for `frame_timeout` counts one missed frame per
`frame_period` from then on (flag "camera_timeout"), so a Beta confidence reaches its
floor frame_timeout + (window - 1) * frame_period after the last frame. Clutch or a lost
teleoperation link hold the last target (autonomy off, w = 0), and the filter restarts at
x_cmd when the operator is live again. Non-finite positions fall back to the operator's
command x_cmd (or hold, if x_cmd itself is not finite) and are flagged; an invalid R_cmd
drops to holding or None and is flagged.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from controller._servo_math import clip3, finite3, toward3
from controller.confidence import ConfidenceSource
from controller.intent import Backend, IntentEstimator
from controller.paradigms import (
    ALIGNING,
    OrientationAligner,
    TaskGeometry,
    blend_axis,
    is_rotation,
    needle_plane_error,
    needle_plane_goal,
    pull_hold,
    robot_target,
)
from controller.surgeme import Surgeme
from controller.throws import ThrowSequence

Vec3 = tuple[float, float, float]


class CiacConfig(BaseModel):
    """Everything C-IAC needs besides the confidence source (task frame, SI units)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    entry_points: tuple[Vec3, ...] = Field(min_length=1, description="x_1..x_N on the wound")
    workspace_lo: Vec3
    workspace_hi: Vec3
    positioning_height: float = Field(description="z target in Positioning")
    handoff_height: float = Field(description="z target in Hand-off")
    pull_height: float = Field(description="lowest z target in Pull")
    dt: float = Field(0.001, gt=0, description="control period the filter assumes")
    L1: float = Field(100.0, gt=0, description="operator stiffness, N/m")
    L2: float = Field(15.0, ge=0, description="operator viscosity, N s/m")
    q: float = Field(1.0, gt=0, description="target acceleration noise density, m^2/s^3")
    r: float = Field(1e-8, gt=0, description="variance of the model's target reading, m^2")
    lead: float = Field(0.05, ge=0, description="prediction horizon of tau_hat, s (the link delay)")
    intent_backend: Backend = Field(
        "filterpy", description="filterpy (reference) or scalar: the same estimate to 1e-9 m, a few times cheaper"
    )
    dwell: float = Field(0.1, ge=0, description="surgeme persistence before it counts, s")
    mask_slew: float = Field(0.25, ge=0, description="time for a mask to go 0 <-> 1, s")
    reindex_on_handback: bool = Field(
        True, description="a paradigm handing an axis back re-indexes the operator's share there instead of moving the target"
    )
    robot_speed: float = Field(0.05, gt=0, description="fastest motion of tau_r, m/s")
    needle_normal_tool: Vec3 = (0.0, 0.0, 1.0)
    turn_rate: float = Field(0.5, gt=0, description="fastest autonomous turn, rad/s")
    release_angle: float = Field(1e-3, gt=0, description="handed back to the operator within, rad")
    frame_timeout: float | None = Field(
        0.1, gt=0, description="no camera frame for this long counts as misses, s (None: no camera, e.g. a ramp)"
    )
    frame_period: float = Field(1 / 30, gt=0, description="one missed frame per period while timed out, s")

    @model_validator(mode="after")
    def _inside(self) -> "CiacConfig":
        lo, hi = np.array(self.workspace_lo), np.array(self.workspace_hi)
        if not np.all(np.isfinite(lo)) or not np.all(np.isfinite(hi)) or not np.all(lo < hi):
            raise ValueError(f"workspace_lo {self.workspace_lo} must lie below workspace_hi {self.workspace_hi}")
        for k, point in enumerate(self.entry_points, start=1):
            if not np.all((lo <= point) & (point <= hi)):
                raise ValueError(f"entry point {k} {point} lies outside the workspace")
        for name in ("positioning_height", "handoff_height", "pull_height"):
            if not lo[2] <= getattr(self, name) <= hi[2]:
                raise ValueError(f"{name} {getattr(self, name)} lies outside the workspace's z range")
        if not np.linalg.norm(self.needle_normal_tool) > 0:
            raise ValueError("needle_normal_tool must be a non-zero vector")
        return self


class CiacOutput(NamedTuple):
    """One tick's result: target (3,) in the task frame, orientation 3x3 or None, record
    (a tuple, made every tick: a frozen dataclass's init costs three times as much)."""

    target: np.ndarray
    orientation: np.ndarray | None
    record: dict[str, Any]


class CiacBlender:
    """The C-IAC target of PSM1, one `step` per control tick (see the module docstring)."""

    def __init__(self, config: CiacConfig, confidence: ConfidenceSource) -> None:
        self.config = config
        self.confidence = confidence
        self.geometry = TaskGeometry(
            np.array(config.entry_points), config.positioning_height, config.handoff_height, config.pull_height
        )
        self.throws = ThrowSequence(self.geometry.n_throws, config.dwell)
        self.estimator = IntentEstimator(
            config.L1, config.L2, config.dt, config.q, config.r, lead=config.lead, backend=config.intent_backend
        )
        self.aligner = OrientationAligner(config.turn_rate)
        self._lo, self._hi = list(config.workspace_lo), list(config.workspace_hi)
        self._normal = np.array(config.needle_normal_tool)
        self._last_now: float | None = None

    def reset(self, now: float, x_tool: np.ndarray) -> None:
        """Start (or restart) at the tool position: hold there, throw 1, confidence reset."""
        x = finite3(x_tool)
        if x is None or not math.isfinite(now):
            raise ValueError(f"reset needs a finite time and tool position, got {now!r}, {x_tool!r}")
        self._last_now = float(now)
        self._next_miss = math.inf if self.config.frame_timeout is None else float(now) + self.config.frame_timeout
        self._camera_out = False
        self._target = self._clip(x)
        self._tau_r = list(self._target)
        self._mask = [0.0, 0.0, 0.0]
        self._offset = [0.0, 0.0, 0.0]
        self._hold: tuple[float, float] | None = None
        self._restart_filter = True
        self.throws.reset()
        self.confidence.reset(now)
        self.aligner.release()

    def _clip(self, x: list[float]) -> list[float]:
        """x clipped into the workspace box."""
        return clip3(x, self._lo, self._hi)

    def step(
        self,
        now: float,
        x_cmd: np.ndarray,
        xdot_cmd: np.ndarray,
        x_tool: np.ndarray,
        surgeme: Surgeme | None,
        *,
        u_h: np.ndarray | None = None,
        vision: tuple[bool, bool] | None = None,
        orientation_pedal: bool = False,
        R_cmd: np.ndarray | None = None,
        clutch: bool = False,
        link_ok: bool = True,
    ) -> CiacOutput:
        """One control tick at `now` (s, non-decreasing); see the module docstring."""
        if self._last_now is None:
            raise RuntimeError("CiacBlender.step before reset(now, x_tool)")
        if not math.isfinite(now) or now < self._last_now:
            raise ValueError(f"now must be finite and non-decreasing, got {now!r} after {self._last_now!r}")
        elapsed, self._last_now = now - self._last_now, float(now)
        flags: list[str] = []
        if vision is not None:
            self.confidence.update(*vision)
            timeout = self.config.frame_timeout
            self._next_miss, self._camera_out = (math.inf if timeout is None else now + timeout), False
        elif now >= self._next_miss:  # a frame that does not come shows no marker
            self.confidence.update(False, False)
            self._next_miss, self._camera_out = self._next_miss + self.config.frame_period, True
        if self._camera_out:
            flags.append("camera_timeout")
        lam = self.confidence.value_at(now)
        self.throws.update(now, surgeme)
        paradigm = self.throws.paradigm
        cmd, vel, tool = finite3(x_cmd), finite3(xdot_cmd), finite3(x_tool)
        force = [0.0, 0.0, 0.0] if u_h is None else finite3(u_h)
        live = link_ok and not clutch
        tau_h = tau_r = share = None
        weight = [0.0, 0.0, 0.0]
        if not live:
            flags.append("clutch" if clutch else "link_lost")
            self._restart_filter = True
        elif cmd is None or vel is None or tool is None or force is None:
            flags.append("nonfinite_input")
            self._restart_filter = True
            if cmd is not None:
                self._target = self._clip(cmd)
        else:
            if self._restart_filter:
                self.estimator.reset(cmd)
                self._restart_filter = False
                self._offset = [0.0, 0.0, 0.0]
            raw = self.estimator.step(force, cmd, vel)
            tau_h = self._clip(raw)
            if tau_h != raw:
                flags.append("tau_h_clipped")
            if paradigm == Surgeme.PULL and self._hold is None:
                self._hold = pull_hold(tool, self.geometry)
            elif paradigm != Surgeme.PULL:
                self._hold = None
            goal, mask = robot_target(paradigm, tau_h, self.throws.j, self.geometry, self._hold)
            before = self._mask  # _slew makes new lists of the mask and tau_r
            self._slew(mask, self._clip(goal), elapsed)
            tau_r, after = self._tau_r, self._mask
            weight = [lam * after[0], lam * after[1], lam * after[2]]
            if self.config.reindex_on_handback:
                self._reindex(tau_r, tau_h, [lam * before[0], lam * before[1], lam * before[2]], weight)
            o = self._offset
            share = self._clip([tau_h[0] + o[0], tau_h[1] + o[1], tau_h[2] + o[2]])
            self._target = self._clip([blend_axis(tau_r[0], share[0], weight[0]),
                                       blend_axis(tau_r[1], share[1], weight[1]),
                                       blend_axis(tau_r[2], share[2], weight[2])])
        orientation = self._orient(R_cmd, live, orientation_pedal and paradigm in ALIGNING, elapsed, flags)
        record = self._record(now, lam, weight, tau_r, tau_h, share, surgeme, paradigm, force, orientation, flags)
        return CiacOutput(np.array(self._target), orientation, record)

    def _reindex(self, tau_r: list[float], tau_h: list[float], before: list[float], after: list[float]) -> None:
        """Shift the operator's offset on every axis whose mask fell (weights `before` and
        `after` at this tick's lambda), so that the fall alone leaves w tau_r + (1 - w)
        (tau_h + o) where it was. Lambda's own changes never re-index: a confidence that
        dips and recovers would otherwise ratchet the operator's share toward tau_r."""
        for i in range(3):
            if after[i] < before[i]:
                share = tau_h[i] + self._offset[i]
                kept = before[i] * tau_r[i] + (1.0 - before[i]) * share
                self._offset[i] = (kept - after[i] * tau_r[i]) / (1.0 - after[i]) - tau_h[i]

    def _slew(self, mask: tuple[float, float, float], goal: list[float], elapsed: float) -> None:
        """Move the effective mask and tau_r toward the paradigm's, at their bounded rates.

        With `reindex_on_handback`, tau_r stays where it is on an axis being handed back
        (its mask falling): the paradigm's tau_r there is only tau_h, and following it
        would move the target as much as the fall of the mask would. Both become new lists
        (the record holds the old ones)."""
        slew = self.config.mask_slew
        m_step = math.inf if slew == 0 else elapsed / slew
        r_step = self.config.robot_speed * elapsed
        freeze = self.config.reindex_on_handback
        old_mask, old_r = self._mask, self._tau_r
        self._mask = toward3(old_mask, mask, m_step)
        tau_r = toward3(old_r, goal, r_step)
        if freeze:
            for i in range(3):
                if mask[i] < old_mask[i]:
                    tau_r[i] = old_r[i]
        self._tau_r = tau_r

    def _orient(
        self, R_cmd: np.ndarray | None, live: bool, aligning: bool, elapsed: float, flags: list[str]
    ) -> np.ndarray | None:
        """The autonomous orientation target, or None when the operator's orientation rules.

        Aligning turns toward the needle-plane goal; afterwards the held orientation turns
        back toward the operator's at the same rate and is released once within
        `release_angle`. Clutch, link loss or an invalid R_cmd hold it where it is.
        """
        valid = R_cmd is not None and is_rotation(R_cmd)
        if R_cmd is not None and not valid:
            flags.append("bad_orientation")
        if not (live and valid):
            return None if self.aligner.current is None else self.aligner.current.copy()
        R_cmd = np.asarray(R_cmd, dtype=float)
        if not aligning and self.aligner.current is None:
            return None
        goal = needle_plane_goal(R_cmd, self._normal) if aligning else R_cmd
        current = self.aligner.step(R_cmd, goal, elapsed)
        if not aligning and self.aligner.angle_to(R_cmd) <= self.config.release_angle:
            self.aligner.release()
            return None
        return current.copy()

    def _record(
        self,
        now: float,
        lam: float,
        weight: list[float],
        tau_r: list[float] | None,
        tau_h: list[float] | None,
        share: list[float] | None,
        surgeme: Surgeme | None,
        paradigm: Surgeme,
        force: list[float] | None,
        orientation: np.ndarray | None,
        flags: list[str],
    ) -> dict[str, Any]:
        """Flat, JSON-ready fields; None where a quantity was not computed this tick.

        The lists are this tick's own (the blender replaces, never mutates, its target and
        tau_r), so they are handed over without copies."""
        return {
            "t": now,
            "lambda": lam,
            "lambda_axis": weight,
            "tau_r": tau_r,
            "tau_h": tau_h,
            "tau_h_reindexed": share,  # tau_h + the hand-back offset: what the blend used
            "target": self._target,
            "u_h": force,
            "surgeme_raw": None if surgeme is None else int(surgeme),
            "surgeme": None if self.throws.confirmed is None else int(self.throws.confirmed),
            "paradigm": int(paradigm),
            "j": self.throws.j,
            "done": self.throws.done,
            "stage": self.throws.stage,
            "perp_error": None if orientation is None else needle_plane_error(orientation, self._normal),
            "flags": flags,
        }
