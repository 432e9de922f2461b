"""The suture needle: a 1/2-circle needle (24 mm chord) held rigidly by one jaw at a time.

Geometry lives in the needle frame N, which is PSM1's tool frame while the CHENA holds
the needle: origin at the grasp point on the arc, z_N the jaw axis and the needle plane's
normal (the CHENA keeps the needle plane perpendicular to the jaw). The circle's centre
lies in the x_N-y_N plane at angle `gamma` from x_N. The needle advances tip first by a
rotation about -z_N (so that, with the jaw pointing along -x of the task frame, a push
turns it about +x, from the entry side of the wound to the exit side); the tip sits
pi - beta of arc ahead of the grasp, the back end beta behind it.

State, updated from the ground-truth tool poses and jaw angles (not a pybullet body):
- held by PSM1 (the CHENA) or PSM2 (the needle driver), rigid in its holder's jaw, or,
  once inserted, by the tissue alone when the CHENA opens (it then stays where it is);
- the tip piercing the tissue (deeper than `PIERCE_DEPTH` below z = 0 in the task frame:
  shallower, the tissue only dimples under it) within `entry_radius` of the
  throw's entry mark marks the insertion point (elsewhere it is a stab, recorded), the
  tip rising out of it again at least `entry_radius` away marks the exit point (emerged;
  nearer, the needle was only withdrawn);
- PSM2's jaw closing within `grasp_distance` of the emerged tip takes the needle (from
  the tissue, or from the CHENA once that opens): the pull-out grasp; PSM1's jaw closing
  within `grasp_distance` of the drawn needle's grasp point takes it once PSM2's jaw
  opens: the hand-off "when the jaws close near each other";
- extracted once every point of the arc is above the tissue again.
Tissue mechanics (the needle's track resisting a wrong motion) are not modelled.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: jaw angles (rad) below which a jaw counts as closed, above which as open
JAW_CLOSED = 0.12
JAW_OPEN = 0.35
#: `holder` while the needle sits in the tissue, held by neither jaw
TISSUE = 0
#: the tip counts as out of the tissue again this far above the surface (m)
SURFACE_MARGIN = 0.0005
#: the tissue dimples under the tip this deep before the tip pierces it (m)
PIERCE_DEPTH = 0.001


@dataclass(frozen=True)
class NeedleGeometry:
    """A circular needle in its frame N (m, rad); see the module docstring."""

    radius: float = 0.012
    beta: float = math.radians(30.0)
    gamma: float = 0.0
    samples: int = 25

    @property
    def centre(self) -> np.ndarray:
        return self.radius * np.array([math.cos(self.gamma), math.sin(self.gamma), 0.0])

    def point(self, theta: float) -> np.ndarray:
        """The point theta (rad) of arc ahead of the grasp (travel is about -z_N)."""
        c = self.centre
        a = -theta
        u = -c
        rotated = np.array([math.cos(a) * u[0] - math.sin(a) * u[1], math.sin(a) * u[0] + math.cos(a) * u[1], 0.0])
        return c + rotated

    @property
    def tip(self) -> np.ndarray:
        return self.point(math.pi - self.beta)

    @property
    def back(self) -> np.ndarray:
        return self.point(-self.beta)

    def body(self) -> np.ndarray:
        """(samples, 3) points from the back end to the tip, frame N."""
        return np.array([self.point(t) for t in np.linspace(-self.beta, math.pi - self.beta, self.samples)])


@dataclass
class NeedleEvent:
    time: float
    kind: str  # inserted, emerged, grasped, released, extracted, handed_off
    detail: dict = field(default_factory=dict)


class Needle:
    """Where the needle is and who holds it; `update` once per state sample."""

    def __init__(self, geometry: NeedleGeometry, T_task_world: np.ndarray, entry_task: np.ndarray,
                 grasp_distance: float = 0.004, entry_radius: float = 0.006) -> None:
        self.geometry = geometry
        self.entry_radius = entry_radius
        self._stabbing = False
        self.T_task_world = np.asarray(T_task_world, dtype=float)
        self.grasp_distance = grasp_distance
        self.holder = 1
        self.T_jaw_needle = np.eye(4)  # the needle in its holder's tool frame
        self.T_world_needle = np.eye(4)
        self.new_throw(entry_task)
        self.entry_point: np.ndarray | None = None  # task frame, where the tip went in
        self.exit_point: np.ndarray | None = None
        self.events: list[NeedleEvent] = []
        self._tip_n = np.append(geometry.tip, 1.0)
        self._body_n = np.hstack([geometry.body(), np.ones((geometry.samples, 1))])
        self._other_closed_near = False

    def new_throw(self, entry_task: np.ndarray) -> None:
        """Forget the last throw's passage; the next one counts from `entry_task` (task frame)."""
        self.inserted = self.emerged = self.extracted = False
        self.entry_point = self.exit_point = None
        self._entry_mark = np.asarray(entry_task, dtype=float)

    def tip_task(self) -> np.ndarray:
        return (self.T_task_world @ self.T_world_needle @ self._tip_n)[:3]

    def tip_world(self) -> np.ndarray:
        return (self.T_world_needle @ self._tip_n)[:3]

    def grasp_world(self) -> np.ndarray:
        """The CHENA's grasp point on the needle (the needle frame's origin), world frame."""
        return self.T_world_needle[:3, 3].copy()

    def body_task(self) -> np.ndarray:
        return (self.T_task_world @ self.T_world_needle @ self._body_n.T).T[:, :3]

    def update(self, now: float, T_world_tip: dict[int, np.ndarray], jaw: dict[int, float]) -> None:
        """Follow the holder's jaw, then the passage through the tissue, then any transfer."""
        self.T_world_needle = (self.T_jaw_needle if self.holder == TISSUE
                               else T_world_tip[self.holder] @ self.T_jaw_needle)
        tip = self.tip_task()
        below = tip[2] < -PIERCE_DEPTH
        out = tip[2] > SURFACE_MARGIN  # out of the tissue again (hysteresis against tremor at the surface)
        if not self.inserted and below and not self._stabbing:
            if float(np.hypot(*(tip[:2] - self._entry_mark[:2]))) <= self.entry_radius:
                self.inserted, self.entry_point = True, tip.copy()
                self.events.append(NeedleEvent(now, "inserted", {"point": tip.tolist()}))
            else:  # into the tissue away from the mark: a stab, not this throw's passage
                self._stabbing = True
                self.events.append(NeedleEvent(now, "stab", {"point": tip.tolist()}))
        elif self._stabbing and not below:
            self._stabbing = False
        elif self.inserted and not self.emerged and out:
            if float(np.hypot(*(tip[:2] - self.entry_point[:2]))) >= self.entry_radius:
                self.emerged, self.exit_point = True, tip.copy()
                self.events.append(NeedleEvent(now, "emerged", {"point": tip.tolist()}))
            else:  # drawn back out where it went in
                self.inserted, self.entry_point = False, None
                self.events.append(NeedleEvent(now, "withdrawn", {"point": tip.tolist()}))
        if self.emerged and not self.extracted and self.holder == 2 and float(self.body_task()[:, 2].min()) > 0.0:
            self.extracted = True
            self.events.append(NeedleEvent(now, "extracted"))
        self._transfer(now, T_world_tip, jaw)

    def _transfer(self, now: float, T_world_tip: dict[int, np.ndarray], jaw: dict[int, float]) -> None:
        if self.holder == TISSUE:  # PSM2 takes it from the tissue by the emerged tip
            if self.emerged and jaw[2] <= JAW_CLOSED and self._near(T_world_tip[2], self.tip_world()):
                self.events.append(NeedleEvent(now, "grasped", {"arm": 2}))
                self._hand_over(now, 2, T_world_tip[2])
            return
        if self.holder == 1 and self.inserted and not self.extracted and jaw[1] >= JAW_OPEN:
            self._hand_over(now, TISSUE, None)  # the CHENA opens: the tissue holds the needle
            return
        other = 2 if self.holder == 1 else 1
        # PSM2 takes the emerged tip (pull-out); PSM1's CHENA takes the drawn needle's grasp point
        if other == 2:
            spot, allowed = self.tip_world(), self.emerged
        else:
            spot, allowed = self.grasp_world(), self.extracted
        ready = allowed and jaw[other] <= JAW_CLOSED and self._near(T_world_tip[other], spot)
        if ready and not self._other_closed_near:
            self.events.append(NeedleEvent(now, "grasped", {"arm": other}))
        self._other_closed_near = ready
        if ready and jaw[self.holder] >= JAW_OPEN:
            self._hand_over(now, other, T_world_tip[other])

    def _near(self, T_world_jaw: np.ndarray, spot: np.ndarray) -> bool:
        return float(np.linalg.norm(T_world_jaw[:3, 3] - spot)) <= self.grasp_distance

    def _hand_over(self, now: float, to: int, T_world_jaw: np.ndarray | None) -> None:
        previous, self.holder = self.holder, to
        if to == TISSUE:
            self.T_jaw_needle = self.T_world_needle.copy()  # fixed in the world
            kind = "left_in_tissue"
        elif to == 1:  # the CHENA seats the needle in its fixed pose
            self.T_jaw_needle = np.eye(4)
            kind = "handed_off"
        else:
            self.T_jaw_needle = np.linalg.inv(T_world_jaw) @ self.T_world_needle
            kind = "taken"
        if to != TISSUE:
            self.T_world_needle = T_world_jaw @ self.T_jaw_needle
        self._other_closed_near = False
        self.events.append(NeedleEvent(now, kind, {"from": previous, "to": to}))
