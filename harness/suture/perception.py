"""What the operator makes of the 2D display: positions and orientations with persistent errors.

Across the image a position is judged well; along the line of sight (depth) several times
worse, and both errors grow with the separation from what the point is judged against
(Weber-like), as in the reaching model. Orientation: a turn within the image plane is
seen well, a tilt out of it poorly (no stereo). Each misjudgement persists: it is an
Ornstein-Uhlenbeck process per perceived quantity with time constant `perception_time`,
so a second look mostly agrees with the first; white noise per look would have the
operator chase noise. The display's delay is the runner's (what it shows is late).
"""
from __future__ import annotations

import math

import numpy as np

from controller.paradigms import rotation_about
from harness.suture.skill import SutureSkill


class Display:
    """The operator's reading of the display; `rng` is the operator's generator (shared)."""

    def __init__(self, skill: SutureSkill, R_world_view: np.ndarray, rng: np.random.Generator) -> None:
        self.skill = skill
        self.R_world_view = np.asarray(R_world_view, dtype=float)
        self.rng = rng
        self._percepts: dict[str, tuple[float, np.ndarray]] = {}

    def _unit_noise(self, key: str, now: float) -> np.ndarray:
        """The unit-variance Ornstein-Uhlenbeck state of one perceived quantity, advanced to `now`."""
        tau = self.skill.perception_time
        last = self._percepts.get(key)
        if last is None:
            value = self.rng.normal(0.0, 1.0, 3)
        else:
            decay = math.exp(-(now - last[0]) / tau)
            value = decay * last[1] + math.sqrt(1.0 - decay * decay) * self.rng.normal(0.0, 1.0, 3)
        self._percepts[key] = (now, value)
        return value

    def point(self, key: str, now: float, p: np.ndarray, reference: np.ndarray, contact: bool = False) -> np.ndarray:
        """p as the display shows it: noise across the image and, larger, in depth, growing with
        the separation from what it is judged against; in contact the tissue shows the depth."""
        r = self.skill.reach
        separation = float(np.linalg.norm(reference - p))
        lateral = r.lateral_noise + r.lateral_slope * separation
        depth = r.contact_noise if contact else r.depth_noise + r.depth_slope * separation
        return p + self.R_world_view @ (self._unit_noise(key, now) * np.array([lateral, lateral, depth]))

    def rotation(self, now: float, R: np.ndarray) -> np.ndarray:
        """R as judged on the display: tilts out of the image far less certain than turns in it."""
        s = self.skill
        sigma = np.array([s.orientation_noise_depth, s.orientation_noise_depth, s.orientation_noise_image])
        v = self.R_world_view @ (self._unit_noise("rotation", now) * sigma)
        angle = float(np.linalg.norm(v))
        return R if angle == 0.0 else rotation_about(tuple(v / angle), angle) @ R

