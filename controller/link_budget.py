"""Budgets on the inputs autonomy depends on: the teleoperation link and the camera feed.

C-IAC predicts the operator's target from the delayed master stream and trusts its own
target as far as the camera sees the markers. Both assumptions fail quietly: a link
whose delay grows makes the prediction stale, and a camera that stops or freezes keeps
the last (good) visibility in the confidence. Each budget here turns autonomy off
(lambda 0, the operator's target only) while it is broken, and back on once it has been
within budget for `recovery` s; the controller reports each switch as an event.

`LinkBudget` (per master), on every new sample: the one-way delay is the receive time
minus the device's timestamp (minus `clock_offset`, the device clock's lead over the
controller's; 0 in the harness, whose devices stamp on the injected clock). Latency
beyond `max_latency` (100 ms; the nominal link is 50 ms) or jitter (the delay's excess
over its running floor, which follows a lower delay at once and rises 1 ms per s)
beyond `max_jitter` (20 ms) breaks the budget on the sample that shows it.

`CameraWatch`: no new frame for `timeout` (100 ms, three frames at 30 Hz), or
`frozen_limit` (3) frames in a row that the tracker refuses as frozen or stale, breaks
it: autonomy goes off at that tick, i.e. within 3 frame periods, instead of waiting for
a confidence window (BetaConfidence.frames_to_floor frames) to empty. Occlusions are not
camera faults: they are misses, and BetaConfidence reaches its floor after
`frames_to_floor` (its window) consecutive misses by itself.
"""
from __future__ import annotations

import math


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


class LinkBudget:
    """Latency and jitter budget of one master's stream."""

    def __init__(self, max_latency: float = 0.100, max_jitter: float = 0.020, recovery: float = 0.5,
                 clock_offset: float = 0.0, floor_rise: float = 0.001) -> None:
        self.max_latency = _positive("max_latency", max_latency)
        self.max_jitter = _positive("max_jitter", max_jitter)
        self.recovery = _positive("recovery", recovery)
        self.floor_rise = _positive("floor_rise", floor_rise)
        if not math.isfinite(clock_offset):
            raise ValueError(f"clock_offset must be finite, got {clock_offset!r}")
        self.clock_offset = float(clock_offset)
        self.ok = True
        self.reason = ""
        self.latency = math.nan  # s, of the newest sample
        self.jitter = 0.0  # s over the floor, of the newest sample
        self._floor = math.inf
        self._last = -math.inf
        self._good_since: float | None = None

    def sample(self, received_at: float, device_time: float) -> bool:
        """Judge one new sample; True if `ok` changed."""
        delay = received_at - device_time - self.clock_offset
        if self._floor == math.inf:
            self._floor = delay
        else:
            # min and max spelled out: the builtins cost as much again, on every sample
            elapsed = received_at - self._last
            risen = self._floor + self.floor_rise * (elapsed if elapsed > 0.0 else 0.0)
            self._floor = risen if risen < delay else delay
        self._last = received_at
        self.latency, self.jitter = delay, delay - self._floor
        if not delay <= self.max_latency:  # also a NaN
            return self._breach(f"latency {delay * 1e3:.1f} ms beyond {self.max_latency * 1e3:.0f} ms")
        if self.jitter > self.max_jitter:
            return self._breach(f"jitter {self.jitter * 1e3:.1f} ms beyond {self.max_jitter * 1e3:.0f} ms")
        if self.ok:
            return False
        if self._good_since is None:
            self._good_since = received_at
        if received_at - self._good_since >= self.recovery:
            self.ok, self.reason = True, f"within budget for {self.recovery:g} s"
            return True
        return False

    def _breach(self, reason: str) -> bool:
        self._good_since = None
        changed, self.ok = self.ok, False
        if changed:
            self.reason = reason
        return changed


class CameraWatch:
    """Whether the endoscope feed is live: new, unfrozen frames at least every `timeout` s."""

    def __init__(self, timeout: float = 0.100, frozen_limit: int = 3, recovery: float = 0.1) -> None:
        self.timeout = _positive("timeout", timeout)
        self.recovery = _positive("recovery", recovery)
        if frozen_limit < 1:
            raise ValueError(f"frozen_limit must be >= 1, got {frozen_limit!r}")
        self.frozen_limit = frozen_limit
        self.ok = True
        self.reason = ""
        self._last_frame: float | None = None
        self._frozen = 0
        self._good_since: float | None = None

    def tick(self, now: float) -> bool:
        """Once per control tick without a new frame; True if `ok` changed."""
        if self._last_frame is None:
            self._last_frame = now  # the feed's deadline starts with the controller
        silent = now - self._last_frame
        if self.ok and silent > self.timeout:
            self.ok, self.reason, self._good_since = False, f"no new frame for {silent * 1e3:.0f} ms", None
            return True
        return False

    def frame(self, now: float, frozen: bool) -> bool:
        """A new frame arrived; `frozen` if the tracker refused it as frozen or stale. True if `ok` changed."""
        self._last_frame = now
        self._frozen = self._frozen + 1 if frozen else 0
        if self._frozen >= self.frozen_limit:
            self._good_since = None
            if self.ok:
                self.ok, self.reason = False, f"{self._frozen} frozen or stale frames in a row"
                return True
            return False
        if frozen or self.ok:
            return False
        if self._good_since is None:
            self._good_since = now
        if now - self._good_since >= self.recovery:
            self.ok, self.reason = True, "live frames again"
            return True
        return False
