"""Autonomy off (lambda 0, the operator's target only) when the link or the camera breaks its budget."""
import math

import numpy as np
import pytest
from test_controller_faults_support import PERIOD, engaged_bed

from controller.ciac import CiacBlender, CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.confidence import LinearRampConfidence
from controller.controller import CameraInput
from controller.link_budget import CameraWatch, LinkBudget
from controller.surgeme import Surgeme
from controller.teleop import TeleopMapping
from controller.vision import MarkerTracker
from firmware_io.endoscope import CameraModel, Frame
from firmware_io.sigma7_frames import Buttons, Sigma7State


class Recording:
    """An identity assistance that notes what the controller told it each tick."""

    def __init__(self):
        self.autonomy: list[tuple[float, bool, bool]] = []

    def target(self, now, arm, human, measured, master, live=True, autonomy=True):
        self.autonomy.append((now, live, autonomy))
        return human

    def observe(self, keydot_seen, charuco_seen):
        pass

    def record(self):
        return {}


def _delayed_run(bed, delays):
    """One tick per entry of `delays`: the frame the device samples now arrives `delay` later."""
    for delay in delays:
        bed.delay = delay
        bed.tick()


def _bed_with(budget=None):
    bed = engaged_bed(delay=0.050, budget=budget)
    assist = bed.controller.assistance[1] = Recording()
    return bed, assist


def _off_since(assist):
    return next(t for t, _, autonomy in assist.autonomy if not autonomy)


def test_latency_beyond_100_ms_turns_autonomy_off_on_the_sample_that_shows_it_and_back_after_recovery():
    bed, assist = _bed_with(LinkBudget(max_jitter=1.0))  # latency alone
    ramp_up = [0.050 + 0.0005 * k for k in range(200)]  # 50 ms to 150 ms, frames stay in order
    _delayed_run(bed, [0.050] * 100 + ramp_up + [0.150] * 200)
    event = bed.events("link_budget")[0]
    # on the first sample later than 100 ms (arrivals are seen on 1 ms ticks)
    assert event.detail == "latency 101.0 ms beyond 100 ms"
    assert _off_since(assist) == event.time
    assert bed.state == "ENABLED"  # the human keeps control: no HOLD, no FAULT
    _delayed_run(bed, [0.150 - 0.0005 * k for k in range(200)] + [0.050] * 700)
    back = bed.events("link_ok")[0]
    assert back.time > event.time + 0.5 and assist.autonomy[-1][2]


def test_jitter_beyond_20_ms_turns_autonomy_off():
    bed, assist = _bed_with()
    _delayed_run(bed, [0.050] * 100 + [0.050 + 0.001 * k for k in range(40)] + [0.090] * 150)  # +1 ms a tick
    event = bed.events("link_budget")[0]
    assert event.detail == "jitter 21.0 ms beyond 20 ms"  # the first arrival 21 ms over the 50 ms floor
    assert _off_since(assist) == event.time


def test_link_budget_refuses_bad_settings_and_judges_nan_as_a_breach():
    with pytest.raises(ValueError, match="max_latency"):
        LinkBudget(max_latency=0.0)
    budget = LinkBudget()
    assert budget.sample(1.0, 0.95) is False and budget.ok
    assert budget.sample(1.001, math.nan) is True and not budget.ok


def _noise(seed):
    return np.random.default_rng(seed).integers(0, 255, (480, 640, 3), dtype=np.uint8)


class Feed:
    """A frame source: `offer` one frame, `read` hands it out once."""

    def __init__(self):
        self.frame = None

    def offer(self, frame):
        self.frame = frame

    def read(self):
        frame, self.frame = self.frame, None
        return frame


def _camera_bed():
    bed, assist = _bed_with()
    feed = Feed()
    bed.controller.camera = CameraInput(feed, MarkerTracker(CameraModel()), watch=CameraWatch())
    return bed, assist, feed


def _frames(bed, feed, seconds, image=None, frozen_at=None):
    """Frames at 30 Hz for `seconds`: fresh noise, or one image frozen (same capture time).
    Returns the times at which the controller read them."""
    sequence, read = getattr(bed, "_camera_sequence", 0), []
    for _ in range(round(seconds / PERIOD)):
        now = bed.clock.now() + PERIOD
        if round(now * 1e6) % 33_000 < 1000:
            sequence += 1
            stamp = now if frozen_at is None else frozen_at
            feed.offer(Frame(_noise(sequence) if image is None else image, stamp, sequence))
            read.append(now)
        bed.tick()
    bed._camera_sequence = sequence
    return read


def test_a_camera_that_stops_turns_autonomy_off_within_three_frame_periods():
    bed, assist, feed = _camera_bed()
    last = _frames(bed, feed, 0.2)[-1]
    assert bed.events("camera_stale") == [] and assist.autonomy[-1][2]
    bed.run(0.2)
    stale = bed.events("camera_stale")[0]
    assert stale.arm == 0 and "no new frame" in stale.detail
    assert stale.time - last == pytest.approx(0.101) and _off_since(assist) == stale.time
    _frames(bed, feed, 0.3)
    assert bed.events("camera_ok") and assist.autonomy[-1][2]


def test_a_frozen_camera_turns_autonomy_off_on_the_third_frozen_frame():
    bed, assist, feed = _camera_bed()
    _frames(bed, feed, 0.2)
    image, stamp = _noise(99), bed.clock.now()
    copies = _frames(bed, feed, 0.2, image=image, frozen_at=stamp)
    stale = bed.events("camera_stale")[0]
    assert "3 frozen or stale frames" in stale.detail
    assert stale.time == copies[3]  # the first copy is a new image; the next three are frozen
    assert _off_since(assist) == stale.time


def test_ciac_hands_back_the_operator_target_with_lambda_0_when_autonomy_is_off():
    class Push:
        def current(self, now):
            return Surgeme.PUSH

    config = CiacConfig(entry_points=((0.0, 0.0, 0.0),), workspace_lo=(-0.1, -0.1, -0.1), workspace_hi=(0.1, 0.1, 0.1),
                        positioning_height=0.004, handoff_height=0.02, pull_height=0.01, frame_timeout=None)
    mapping = TeleopMapping(np.eye(3), 0.3)
    assist = CiacAssistance(CiacBlender(config, LinearRampConfidence(0.1, 0.8)), np.eye(4), Push(), mapping)
    master = Sigma7State(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), 0.3, 0.0, Buttons.PRESENCE)
    human = np.eye(4)
    human[:3, 3] = (0.01, 0.02, 0.0)
    now = 0.0
    for _ in range(300):
        now += PERIOD
        blended = assist.target(now, 1, human, human, master)
    assert assist.record()["lambda"] == pytest.approx(0.8)
    assert np.linalg.norm(blended[:3, 3] - human[:3, 3]) > 1e-3  # Push pulls it to the entry point
    out = assist.target(now + PERIOD, 1, human, human, master, autonomy=False)
    assert out is human and assist.record()["lambda"] == 0.0
    assert "autonomy_off" in assist.record()["flags"]
