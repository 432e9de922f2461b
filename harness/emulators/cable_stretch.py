"""Cable stretch: why the PSM's encoders do not tell exactly where its tool is.

The dVRK PSM drives its wrist and shaft through cables, and its encoders sit on the
motors, so the joint values it reports differ from the true joint values by a small,
pose- and load-dependent amount. This model gives each joint a seeded constant offset
drawn uniformly within a per-joint bound, plus an optional compliance term
proportional to the joint's motor load. The emulator publishes `measured(q_true)` on
the bus (as a real arm's encoders do) and keeps the true values as ground truth, so
vision has something real to be better than.

Default bounds: 3 mrad on yaw and pitch, 1.5 mm on the insertion, 15 mrad on roll,
20 mrad on the wrist joints and 10 mrad on the jaw (about 1.5 mm of tool-tip error at
a typical 0.15 m insertion, and half a degree of tool orientation on average: the
cable-driven wrist stretches most). Compliance defaults to zero.
"""
from __future__ import annotations

from collections.abc import Sequence
from operator import add, sub

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

_Seven = tuple[float, float, float, float, float, float, float]


class CableStretchConfig(BaseModel):
    """Knobs of the model, per bus joint (six arm joints, then the jaw)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    offset_bound: _Seven = Field(
        (0.003, 0.003, 0.0015, 0.015, 0.02, 0.02, 0.01),
        description="constant offsets are uniform in [-bound, bound] (rad; m for insertion); the cable-driven "
        "roll and wrist stretch most (about a degree, cf. Haghighipanah et al. 2015)",
    )
    compliance: _Seven = Field(
        (0.0,) * 7, description="extra offset per unit motor load (rad/(N m); m/N for insertion)"
    )
    seed: int = 0

    def model_post_init(self, __context: object) -> None:
        if any(b < 0.0 for b in self.offset_bound):
            raise ValueError(f"offset_bound must be non-negative, got {self.offset_bound}")


class CableStretch:
    """measured = true + constant offset + compliance * load, per joint (plain floats and `map`: 1 kHz path)."""

    def __init__(self, config: CableStretchConfig | None = None) -> None:
        self.config = config or CableStretchConfig()
        bound = np.asarray(self.config.offset_bound)
        rng = np.random.default_rng(self.config.seed)
        self.offsets: tuple[float, ...] = tuple((rng.uniform(-1.0, 1.0, size=7) * bound).tolist())
        self._compliance = self.config.compliance
        self._loaded = any(self._compliance)

    def measured(self, q_true: Sequence[float], load: Sequence[float] | None = None) -> list[float]:
        """Encoder readings for the true joint values `q_true` (7) under motor `load` (7, optional)."""
        if self._loaded and load is not None:
            return [q + o + c * f for q, o, c, f in zip(q_true, self.offsets, self._compliance, load, strict=True)]
        _require_seven(q_true)
        return list(map(add, q_true, self.offsets))

    def true_for(self, q_measured: Sequence[float], load: Sequence[float] | None = None) -> list[float]:
        """The true joint values at which the encoders read `q_measured` under `load`.

        The firmware servoes on its encoders, so the emulator drives the true joints here.
        """
        if self._loaded and load is not None:
            return [q - o - c * f for q, o, c, f in zip(q_measured, self.offsets, self._compliance, load, strict=True)]
        _require_seven(q_measured)
        return list(map(sub, q_measured, self.offsets))


def _require_seven(values: Sequence[float]) -> None:
    if len(values) != 7:
        raise ValueError(f"cable stretch takes the 7 bus joints, got {len(values)} values")
