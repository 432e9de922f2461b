"""A bimanual suturing operator: four throws on a delayed 2D display, ground truth per tick.

The right hand (PSM1, the CHENA) positions the needle at the entry point and pushes it
along its arc; the left hand (PSM2) takes the emerged tip, pulls the needle out, after the
first throws pulls thread (Other), and hands the needle back. Each gesture is a loop of
perception and minimum-jerk submovements (see `harness.suture.hand`): what the display
showed a display-delay ago, seen with noise that is larger in depth and for tilts out of
the image plane, is compared with the gesture's aim; a submovement follows after the
reaction time if it looks off, the gesture ends once it looks right for the dwell time.
One decision at a time serves both hands (a correction of the holding hand delays the
working one). The holding right hand is kept steady above the tissue: its drift across
the wound and in height is corrected, sliding along the wound is not.

`assisted` is an operator trained with C-IAC (the paper's participants trained eight
sessions on the system): once the needle plane looks roughly right it holds the
orientation pedal (C-IAC's needle-plane alignment) for the rest of Positioning and in
Push, and, since Positioning holds the height at the touching height, goes for the entry
mark without stopping above it first. Nothing else in the
model depends on the controller. `surgeme` is the ground truth of the current tick.
`realigns` (emulate's operator, at wall clock) turns the wrist to a tool that does not
follow (`_realign`); the lock-step runs leave it off, so that the recorded studies stay
what their commands reproduce (in them a tool caught in a push stays still for seconds,
and turning the wrist there changes a run: novice seed 2, traditional, 55.3 -> 60.7 s).
A push that leaves the needle out of the tissue (the tip turned up past the hover height
without entering at the mark) sends the operator back to that throw's Positioning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.surgeme import Surgeme
from harness.operators.min_jerk import fitts_duration
from harness.suture.skill import SutureSkill
from harness.suture.hand import Hand, rotation_between
from harness.suture.perception import Display
from harness.suture.needle import PIERCE_DEPTH
from harness.suture.world import PRESS, SutureWorld

OPEN, CLOSED = 0.6, 0.0  # gripper angles, rad
PULL_DIRECTION = np.array([0.0, 0.5, math.sqrt(0.75)])  # task frame: up and across the wound
#: the ground-truth surgeme of each stage of a throw (thread pulling is Other)
STAGE_SURGEME = {"position": Surgeme.POSITIONING, "push": Surgeme.PUSH, "pull": Surgeme.PULL,
                 "thread": Surgeme.OTHER, "handoff": Surgeme.HAND_OFF}
THREAD_DIRECTION = np.array([0.2, 0.6, 0.77]) / np.linalg.norm([0.2, 0.6, 0.77])
#: A tool that looks still (tip within STILL_TIP, turned less than STILL_TURN) for
#: NOT_FOLLOWING_FOR while its hand travels NOT_FOLLOWING_TRAVEL (master frame) is read as
#: not following: the controller holds the arm (after a master-link gap, say) until the
#: wrist matches the tool again.
STILL_TIP = 2e-5  # m
STILL_TURN = math.radians(0.2)
NOT_FOLLOWING_TRAVEL = 2e-3  # m
NOT_FOLLOWING_FOR = 2.0  # s


@dataclass(frozen=True)
class View:
    """What the display shows (ground truth, delivered a display-delay late)."""

    time: float
    T_world_tool: dict[int, np.ndarray]
    jaw: dict[int, float]
    holder: int
    needle_tip: np.ndarray
    needle_grasp: np.ndarray
    inserted: bool  # through the tissue at this throw's entry mark (a stab elsewhere is not)
    emerged: bool
    extracted: bool


class SutureOperator:
    """Both hands; `update(now, view)` returns the two master states (1: right, 2: left)."""

    def __init__(self, skill: SutureSkill, world: SutureWorld, R_world_hand: np.ndarray, R_world_view: np.ndarray,
                 scale: float, throws: int, seed: int, hand_rotations: dict[int, np.ndarray],
                 assisted: bool = False, realigns: bool = False) -> None:
        self.skill, self.world, self.assisted, self.realigns = skill, world, assisted, realigns
        self._up = world.T_world_task[:3, 2].copy()
        self.rng = np.random.default_rng(seed)
        self.display = Display(skill, R_world_view, self.rng)
        r = skill.reach
        self.hands = {1: Hand(R_world_hand, scale, r.tremor_amplitude, r.tremor_frequency, 0.0, CLOSED),
                      2: Hand(R_world_hand, scale, r.tremor_amplitude, r.tremor_frequency, 0.7, OPEN)}
        for arm, hand in self.hands.items():  # aligned with the tool, as the dVRK needs to engage
            hand.rotation = np.array(hand_rotations[arm], dtype=float)
        self.plan = [(j, s) for j in range(1, throws + 1) for s in self._stages(j)]
        self.step = 0
        self.done = False
        self.transitions: list[tuple[float, int, Surgeme]] = [(0.0, 1, Surgeme.POSITIONING)]
        self._ready = {1: 0.0, 2: 0.0}
        #: per arm: the tool pose seen still, the hand's position and the time then, whether turning to it
        self._still: dict[int, tuple[np.ndarray, np.ndarray, float, bool]] = {}
        self.realignments = 0
        self._next_decision = r.reaction_time
        self._enter(0.0)

    def _stages(self, j: int) -> list[str]:
        return ["position", "push", "pull"] + (["thread"] if j <= self.world.task.thread_throws else []) + ["handoff"]

    # -- bookkeeping ---------------------------------------------------------------------
    @property
    def throw(self) -> int:
        return self.plan[min(self.step, len(self.plan) - 1)][0]

    @property
    def stage(self) -> str:
        return self.plan[min(self.step, len(self.plan) - 1)][1]

    @property
    def surgeme(self) -> Surgeme:
        return STAGE_SURGEME[self.stage]

    def _enter(self, now: float) -> None:
        s = self.skill
        self.phase = "start"
        self._dwell_until: float | None = None
        self._tries = 0
        self._hold_point: np.ndarray | None = None
        self._placed = False  # Hand-off: the right tool has reached the spot
        pause = self.rng.exponential(s.hesitation_mean) if self.rng.random() < s.hesitation_probability else 0.0
        self._next_decision = max(self._next_decision, now + pause)
        self.hands[1].pedal = self.assisted and self.stage == "push"
        if self.stage == "push":
            self._push_start_rotation = self.hands[1].rotation_at(now)

    def _advance(self, now: float) -> None:
        self.step += 1
        if self.step >= len(self.plan):
            self.done = True
            self.hands[1].pedal = False
            return
        self.transitions.append((now, self.throw, self.surgeme))
        self._enter(now)

    def update(self, now: float, view: View | None) -> dict[int, object]:
        if not self.done and view is not None and now >= self._next_decision:
            self._next_decision = now + 0.5 * self.skill.reach.reaction_time
            if not (self.realigns and self._realign(now, view)):
                getattr(self, f"_{self.stage}")(now, view)
        return {arm: hand.state(now) for arm, hand in self.hands.items()}

    def _realign(self, now: float, view: View) -> bool:
        """Turn the wrist of a hand whose tool is not following to the tool as seen (what
        the dVRK asks before it engages again), and again after each turn while the tool
        stays still; whether a hand did so."""
        for arm, hand in self.hands.items():
            T, travelled = view.T_world_tool[arm], hand.position_at(now)
            still = self._still.get(arm)
            if still is None or not _looks_still(still[0], T):
                self._still[arm] = (T, travelled, now, False)
                continue
            _, start, since, turning = still
            if not self._free(now, arm) or not turning and (
                    now - since < NOT_FOLLOWING_FOR or float(np.linalg.norm(travelled - start)) < NOT_FOLLOWING_TRAVEL):
                continue
            seen = hand.R_hand_world @ self.display.rotation(now, T[:3, :3])
            axis, angle = rotation_between(hand.rotation_at(now), seen)
            self._reach(now, arm, np.zeros(3), first=not turning, axis=hand.R_world_hand @ axis, angle=angle)
            self._still[arm] = (T, travelled, since, True)
            self.realignments += 1
            return True
        return False

    # -- planning ---------------------------------------------------------------------------
    def _free(self, now: float, arm: int) -> bool:
        return now >= self._ready[arm] and not self.hands[arm].busy(now)

    def _reach(self, now: float, arm: int, error: np.ndarray, first: bool = False,
               axis: np.ndarray | None = None, angle: float = 0.0) -> None:
        """A submovement removing a perceived position error (and a wrist error), with motor noise."""
        s, r = self.skill, self.skill.reach
        distance = float(np.linalg.norm(error))
        gain = 1.0 if first else r.correction_gain
        wanted = gain * error + self.rng.normal(0.0, r.motor_noise * distance / math.sqrt(3.0), 3)
        duration = fitts_duration(distance, r.target_width, r.fitts_a, r.fitts_b)
        if angle > 0.0:
            angle = gain * angle * (1.0 + self.rng.normal(0.0, s.rotation_motor_noise))
            axis = axis + self.rng.normal(0.0, s.rotation_motor_noise, 3)
            duration = max(duration, s.rotation_a + abs(angle) / s.rotation_rate)
        self.hands[arm].move(now, duration, wanted, axis, angle)
        self._ready[arm] = now + duration + r.reaction_time

    def _looks_done(self, now: float, ok: bool) -> bool:
        """Dwell on a result that looks right; True once the dwell has passed."""
        if not ok:
            self._dwell_until = None
            return False
        if self._dwell_until is None:
            self._dwell_until = now + self.skill.reach.dwell
        return now >= self._dwell_until

    def _hold(self, now: float, view: View) -> None:
        """Keep the right tool steady above the tissue: correct its drift across the wound or
        down toward the tissue; sliding along the wound or rising away from it does no harm."""
        tip = view.T_world_tool[1][:3, 3]
        if self._hold_point is None:
            self._hold_point = tip.copy()
            return
        if self._free(now, 1):
            error = self._hold_point - self.display.point("tool1", now, tip, self._hold_point)
            along = self.world.T_world_task[:3, 0]
            error = error - (error @ along) * along
            if error @ self._up < 0.0:
                error = error - (error @ self._up) * self._up
            if np.linalg.norm(error) > self.skill.hold_tolerance:
                self._reach(now, 1, error)

    def _leak(self) -> None:
        """Bimanual coupling: part of the left hand's new submovement appears in the right hand."""
        self.hands[1].leak(self.hands[2].motion, self.skill.coupling)

    # -- the gestures ---------------------------------------------------------------------------
    def _position(self, now: float, view: View) -> None:
        """Turn the needle plane to the wound (with a coarse reach), bring the tip over the entry
        point, then touch down until the tissue shows the contact: translations only once
        aligned, so that a wrist turn does not swing the tip."""
        if not self._free(now, 1):
            return
        s = self.skill
        throw = self.world.throws[self.throw - 1]
        entry = self.world.to_world(throw.entry)
        if self.phase == "touch" and self._height(view.needle_tip) < -PIERCE_DEPTH and not view.inserted:
            self.phase, self._dwell_until = "approach", None  # in the tissue off the mark: lift it out
        axis, angle = rotation_between(self.display.rotation(now, view.T_world_tool[1][:3, :3]),
                                       self.world.R_world(throw.R_insert))
        hover = entry + np.array([0.0, 0.0, s.hover])
        if angle > (1.5 if self.phase in ("approach", "touch") else 1.0) * s.orientation_tolerance:
            self._dwell_until = None
            error = hover - self.display.point("needle_tip", now, view.needle_tip, hover)
            self._reach(now, 1, error if self.phase == "start" else np.zeros(3), first=self.phase == "start",
                        axis=axis, angle=angle)
            self.phase = "orient"
            self.hands[1].pedal = False
            return
        if self.assisted and self.phase in ("start", "orient"):
            self.phase = "touch"  # coarsely aligned by hand: the pedal does the rest, the height is held
        self.hands[1].pedal = self.assisted and self.phase == "touch"
        touching = self.phase == "touch"
        aim = entry - np.array([0.0, 0.0, PRESS]) if touching else hover
        contact = self._height(view.needle_tip) <= 0.0003
        error = aim - self.display.point("needle_tip", now, view.needle_tip, aim, contact=contact)
        lateral = error - (error @ self._up) * self._up
        reached = (contact and float(np.linalg.norm(lateral)) <= s.reach.tolerance) if touching else \
            float(np.linalg.norm(error)) <= s.reach.tolerance
        if self._looks_done(now, reached):
            if touching:
                self._advance(now)
            else:
                self.phase, self._dwell_until = "touch", None
            return
        if self._dwell_until is None:
            self._reach(now, 1, error, first=self.phase in ("start", "orient"))
            if not touching:
                self.phase = "approach"

    def _height(self, p_world: np.ndarray) -> float:
        """Height of a world point above the tissue (task z)."""
        return float(self._up @ p_world - self._up @ self.world.T_world_task[:3, 3])

    def _push(self, now: float, view: View) -> None:
        """One circular motion about the needle's own axis as the operator sees it (its centre
        and normal from the perceived tool pose, the axis off by `push_axis_error`), then short
        further turns until the tip shows on the far side."""
        if not self._free(now, 1):
            return
        s = self.skill
        if self.phase != "start" and not view.inserted and self._height(view.needle_tip) > s.hover:
            self._reposition(now)  # the needle is not in the tissue at the mark: position it again
            return
        if self.phase != "start":
            if self._looks_done(now, view.emerged and self._height(view.needle_tip) > 0.001):
                self._advance(now)
                return
            if self._dwell_until is not None:
                return
        T = view.T_world_tool[1]
        grasp = self.display.point("tool1", now, T[:3, 3], T[:3, 3])
        R = self.display.rotation(now, T[:3, :3])
        centre = grasp + R @ self.world.needle.centre
        axis = -R[:, 2] + self.rng.normal(0.0, s.push_axis_error, 3)
        angle = self.world.push_angle if self.phase == "start" else math.radians(12.0)
        self.hands[1].move(now, angle / s.push_rate, np.zeros(3), axis, angle, grasp - centre)
        self._ready[1] = now + angle / s.push_rate + s.reach.reaction_time
        self.phase = "pushing"

    def _reposition(self, now: float) -> None:
        """Back to this throw's Positioning after a push that left the needle out of the
        tissue (it missed, or drew the needle back out where it went in)."""
        self.step -= 1
        self.transitions.append((now, self.throw, self.surgeme))
        self._enter(now)

    def _pull(self, now: float, view: View) -> None:
        """The CHENA lets go (the needle stays in the tissue) and the right wrist turns back; the
        left jaw takes the emerged tip and draws the needle out along the pull direction; the
        right tool is kept steady."""
        self._hold(now, view)
        left, tip2 = self.hands[2], view.T_world_tool[2][:3, 3]
        if self.phase == "start":
            self.hands[1].grip(now, OPEN, self.skill.grip_time)
            left.grip(now, OPEN, self.skill.grip_time)
            self._unwind(now)
            self.phase = "reach"
        if self.phase == "reach" and self._free(now, 2):
            error = self.display.point("needle_tip", now, view.needle_tip, tip2) - tip2
            if self._looks_done(now, float(np.linalg.norm(error)) <= 0.5 * self.world.task.grasp_distance):
                left.grip(now, CLOSED, self.skill.grip_time)
                self._ready[2] = now + self.skill.grip_time + self.skill.reach.reaction_time
                self.phase = "close"
            elif self._dwell_until is None:
                self._reach(now, 2, error, first=self._tries == 0)
                self._tries += 1
        elif self.phase == "close" and self._free(now, 2):
            if view.holder != 2:  # missed: open, aim again
                left.grip(now, OPEN, self.skill.grip_time)
                self._ready[2] = now + self.skill.grip_time
                self.phase, self._dwell_until = "reach", None
                return
            self._draw(now, self.world.task.pull_distance)
            self.phase = "draw"
        elif self.phase == "draw" and self._free(now, 2):
            if view.extracted:
                self._advance(now)
            else:
                self._draw(now, 0.01)

    def _unwind(self, now: float) -> None:
        """With the needle let go, turn the right wrist back by what it turned in the push: by
        feel (proprioception), not by sight, so a tool that the alignment still turns is no
        reason to turn further (this keeps the wrist joints in their range)."""
        hand = self.hands[1]
        axis, angle = rotation_between(hand.rotation_at(now), self._push_start_rotation)
        self._reach(now, 1, np.zeros(3), first=True, axis=hand.R_world_hand @ axis, angle=angle)

    def _draw(self, now: float, distance: float) -> None:
        d = self.world.T_world_task[:3, :3] @ PULL_DIRECTION * distance
        r = self.skill.reach
        duration = fitts_duration(distance, r.target_width, r.fitts_a, r.fitts_b)
        self.hands[2].move(now, duration, d)
        self._leak()
        self._ready[2] = now + duration + r.reaction_time

    def _thread(self, now: float, view: View) -> None:
        self._hold(now, view)
        if not self._free(now, 2):
            return
        r, length = self.skill.reach, self.world.task.thread_length
        if self.phase in ("start", "out"):
            sign = 1.0 if self.phase == "start" else -0.8
            d = sign * length * (self.world.T_world_task[:3, :3] @ THREAD_DIRECTION)
            duration = fitts_duration(abs(sign) * length, r.target_width, r.fitts_a, r.fitts_b)
            self.hands[2].move(now, duration, d)
            self._leak()
            self._ready[2] = now + duration + r.reaction_time
            self.phase = "out" if self.phase == "start" else "back"
        else:
            self._advance(now)

    def _handoff(self, now: float, view: View) -> None:
        """The right tool goes to the hand-off spot over the next entry point and waits there,
        open; the left hand brings the needle's grasp point into its jaw; the CHENA closes on
        it and the left jaw opens."""
        s = self.skill
        spot = self.world.to_world(self.world.handoff_point(self.throw))
        tip1 = view.T_world_tool[1][:3, 3]
        if self.phase == "start":
            self.phase = "meet"
        if self.phase == "meet":
            if not self._placed and self._free(now, 1):
                error = spot - self.display.point("tool1", now, tip1, spot)
                if np.linalg.norm(error) > s.hold_tolerance:
                    self._reach(now, 1, error)
                    return
                self._placed = True
            if self._free(now, 2):
                if self._placed:
                    error = tip1 - self.display.point("needle_grasp", now, view.needle_grasp, tip1)
                    if self._looks_done(now, float(np.linalg.norm(error)) <= 0.5 * self.world.task.grasp_distance):
                        self.hands[1].grip(now, CLOSED, s.grip_time)
                        self._ready[1] = now + s.grip_time + s.reach.reaction_time
                        self.phase = "grasp"
                        return
                    if self._dwell_until is not None:
                        return
                else:
                    error = spot - self.display.point("needle_grasp", now, view.needle_grasp, spot)
                    if np.linalg.norm(error) <= s.hold_tolerance:
                        return
                self._reach(now, 2, error, first=self._tries == 0)
                self._leak()
                self._tries += 1
        elif self.phase == "grasp" and self._free(now, 1):
            if view.holder == 1:
                self._advance(now)
            elif view.jaw[2] < 0.3:
                self.hands[2].grip(now, OPEN, s.grip_time)
                self._ready[1] = now + s.grip_time + s.reach.reaction_time
            else:  # missed: open the CHENA, bring the needle in again
                self.hands[1].grip(now, OPEN, s.grip_time)
                self._ready[1] = now + s.grip_time
                self.phase, self._dwell_until = "meet", None


def _looks_still(T_before: np.ndarray, T_now: np.ndarray) -> bool:
    """Whether a tool moved less than a still one may (STILL_TIP, STILL_TURN) between two views."""
    if float(np.linalg.norm(T_now[:3, 3] - T_before[:3, 3])) > STILL_TIP:
        return False
    cosine = 0.5 * (float(np.trace(T_before[:3, :3].T @ T_now[:3, :3])) - 1.0)
    return cosine >= math.cos(STILL_TURN)
