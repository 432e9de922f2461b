"""One simulated hand on a sigma.7: minimum-jerk submovements of position and wrist together.

A submovement carries the hand from where it is by a displacement and, at the same time,
turns the wrist by an angle about an axis, both on one minimum-jerk profile s(t):

    p(s) = p0 + s d + (Rot(a, s theta) - I) l,     R(s) = Rot(a, s theta) R0

`l` is a lever: with it the hand turns the tool about a point away from the tool tip (the
needle's centre in Push, so that the needle rolls along its own arc); without it (l = 0)
the motion is a plain reach with a wrist correction. Everything is given in the tool's
world frame and mapped through the operator's visuomotor map `R_world_hand` and the
teleoperation scale, as a trained operator does. Tremor rides on top, and part of the
other hand's submovements leaks in on their own profile (bimanual coupling); both are
folded into the next submovement's start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.paradigms import axis_angle, rotation_about
from firmware_io.sigma7 import Buttons, Sigma7State
from harness.operators.min_jerk import min_jerk_profile
from harness.operators.skill import TREMOR_AXES


_ZERO = np.zeros(3)
_ZERO.flags.writeable = False
#: the buttons of a present hand, without and with the orientation pedal (built once: flag arithmetic costs microseconds)
_PRESENT, _PRESENT_ORIENTING = Buttons.PRESENCE, Buttons.PRESENCE | Buttons.ORIENTATION


@dataclass(frozen=True)
class Motion:
    start: float
    duration: float
    p0: np.ndarray
    R0: np.ndarray
    displacement: np.ndarray
    axis: tuple[float, float, float]
    angle: float
    lever: np.ndarray
    #: p0, displacement and lever as plain floats for `at`: it runs up to three times a hand a
    #: tick (the motion and the other hand's leaks), where numpy's cost per call on a 3-vector dominated
    _floats: tuple[list[float], list[float], list[float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_floats", (self.p0.tolist(), self.displacement.tolist(), self.lever.tolist()))

    @property
    def end(self) -> float:
        return self.start + self.duration

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, rotation and angular velocity (hand base frame) at time t.

        Per axis in plain floats, the same operations in the same order as the numpy
        expressions p0 + s d + swung - l and rate (d + theta (a x swung)); the two 3x3
        products stay numpy's (BLAS: `.dot`, the same call as `@`)."""
        s, rate = min_jerk_profile((t - self.start) / self.duration)
        rate /= self.duration
        (px, py, pz), (dx, dy, dz), (lx, ly, lz) = self._floats
        if self.angle == 0.0:
            return (np.array((px + s * dx, py + s * dy, pz + s * dz)), np.array((rate * dx, rate * dy, rate * dz)),
                    self.R0, _ZERO)
        R = rotation_about(self.axis, s * self.angle)
        sx, sy, sz = R.dot(self.lever).tolist()
        ax, ay, az = self.axis
        angle = self.angle
        position = np.array((px + s * dx + sx - lx, py + s * dy + sy - ly, pz + s * dz + sz - lz))
        velocity = np.array((rate * (dx + angle * (ay * sz - az * sy)), rate * (dy + angle * (az * sx - ax * sz)),
                             rate * (dz + angle * (ax * sy - ay * sx))))
        w = rate * angle
        return position, velocity, R.dot(self.R0), np.array((w * ax, w * ay, w * az))


class Hand:
    """Position, wrist, gripper and pedal of one hand (master base frame)."""

    def __init__(self, R_world_hand: np.ndarray, scale: float, tremor_amplitude: float, tremor_frequency: float,
                 phase: float, gripper: float) -> None:
        self.R_world_hand = np.asarray(R_world_hand, dtype=float)
        self.R_hand_world = self.R_world_hand.T
        self.scale = scale
        self.tremor = (tremor_amplitude, 2 * math.pi * tremor_frequency, phase)
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.motion: Motion | None = None
        self._leaks: list[list] = []  # [motion of the other hand, fraction, part already folded in]
        self.gripper = gripper
        self._grip: tuple[float, float, float, float] | None = None  # start, duration, from, to
        self.pedal = False

    def busy(self, now: float) -> bool:
        return (self.motion is not None and now < self.motion.end) or (self._grip is not None and now < self._grip[0] + self._grip[1])

    def _settle(self, now: float) -> None:
        """Fold the finished part of the current motion and of the leaks into the rest pose."""
        if self.motion is not None:
            self.position, _, self.rotation, _ = self.motion.at(now)
            if now >= self.motion.end:
                self.motion = None
        self.position = self.position + self._leaked(now, fold=True)[0]

    def leak(self, motion: Motion, fraction: float) -> None:
        """Bimanual coupling: `fraction` of the other hand's `motion` appears here, on its profile."""
        self._leaks.append([motion, fraction, np.zeros(3)])

    def _leaked(self, now: float, fold: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The leaks' displacement not folded in yet, and their velocity; `fold` folds the
        displacement in and drops the finished leaks (the velocity then stays zeros: unread)."""
        total, velocity = np.zeros(3), np.zeros(3)
        for leak in self._leaks:
            motion, fraction, folded = leak
            position, rate, _, _ = motion.at(now)
            part = fraction * (position - motion.p0) - folded
            total = total + part
            if fold:
                leak[2] = folded + part
            else:
                velocity = velocity + fraction * rate
        if fold:
            self._leaks = [leak for leak in self._leaks if now < leak[0].end]
        return total, velocity

    def move(self, now: float, duration: float, displacement_world: np.ndarray,
             axis_world: np.ndarray | None = None, angle: float = 0.0, lever_world: np.ndarray | None = None) -> None:
        """Start a submovement (tool-world displacement, wrist turn about a world axis, lever)."""
        self._settle(now)
        self.motion = None
        axis = (1.0, 0.0, 0.0)
        if axis_world is not None and angle != 0.0:
            a = self.R_hand_world @ np.asarray(axis_world, dtype=float)
            a = a / np.linalg.norm(a)
            axis = (float(a[0]), float(a[1]), float(a[2]))
        lever = np.zeros(3) if lever_world is None else self.R_hand_world @ np.asarray(lever_world, dtype=float) / self.scale
        self.motion = Motion(now, max(duration, 1e-3), self.position.copy(), self.rotation.copy(),
                             self.R_hand_world @ np.asarray(displacement_world, dtype=float) / self.scale,
                             axis, float(angle), lever)

    def position_at(self, now: float) -> np.ndarray:
        """The hand's position (hand base frame) at `now`, tremor and leaks apart."""
        return self.motion.at(now)[0] if self.motion is not None else self.position

    def rotation_at(self, now: float) -> np.ndarray:
        """The wrist's rotation (hand base frame) at `now`, tremor apart."""
        return self.motion.at(now)[2] if self.motion is not None else self.rotation

    def grip(self, now: float, angle: float, duration: float) -> None:
        self._grip = (now, duration, self.gripper_at(now), angle)

    def gripper_at(self, now: float) -> float:
        if self._grip is None:
            return self.gripper
        start, duration, a, b = self._grip
        s, _ = min_jerk_profile((now - start) / duration)
        value = a + s * (b - a)
        if now >= start + duration:
            self.gripper, self._grip = b, None
        return value

    def state(self, now: float) -> Sigma7State:
        """The master's sample at `now`: the motion, with leaks and tremor on top."""
        if self.motion is not None:
            position, velocity, rotation, omega = self.motion.at(now)
        else:
            position, velocity, rotation, omega = self.position, _ZERO, self.rotation, _ZERO
        amplitude, w, phase = self.tremor
        tremor, tremor_rate = [], []
        for ratio, p in TREMOR_AXES:
            angle = w * ratio * now + phase + p
            tremor.append(amplitude * math.sin(angle))
            tremor_rate.append(amplitude * w * ratio * math.cos(angle))
        buttons = _PRESENT_ORIENTING if self.pedal else _PRESENT
        if self._leaks:
            moved, rate = self._leaked(now)
            position, velocity = position + moved, velocity + rate
        (px, py, pz), (vx, vy, vz) = position.tolist(), velocity.tolist()
        return Sigma7State(position=np.array((px + tremor[0], py + tremor[1], pz + tremor[2])), rotation=rotation,
                           linear_velocity=np.array((vx + tremor_rate[0], vy + tremor_rate[1], vz + tremor_rate[2])),
                           angular_velocity=omega, gripper_angle=self.gripper_at(now), gripper_velocity=0.0,
                           buttons=buttons)


def rotation_between(R_from: np.ndarray, R_to: np.ndarray) -> tuple[np.ndarray, float]:
    """(world axis, angle) of the rotation taking R_from to R_to by a left multiplication."""
    axis, angle = axis_angle(R_to @ R_from.T)
    return np.array(axis), angle
