"""EMA + threshold on hand-made probability streams; the online classifier's sampling and window."""
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from controller.recognition.features import Normalisation
from controller.recognition.filters import EmaThreshold, PostConfig
from controller.recognition.model import SurgemeTransformer
from controller.recognition.online import MAX_GAP_STEPS, OnlineSurgemeClassifier
from controller.surgeme import Surgeme, SurgemeSource
from harness.datasets import Recording
from harness.training.evaluation import UNDECIDED, predict_recording


def onehot(k: int, high: float = 1.0) -> np.ndarray:
    p = np.full(5, (1.0 - high) / 4)
    p[k] = high
    return p


def test_undecided_until_the_average_reaches_the_threshold():
    post = EmaThreshold(10, 0.8)
    assert post.alpha == pytest.approx(2 / 11)
    assert post.update(onehot(2, 0.7)) is None  # 0.7 < 0.8: still undecided
    assert post.update(onehot(2, 0.7)) is None
    # From update 3 on the input is 0.95: ema_k = 0.95 - 0.25 (9/11)^(k-2), i.e.
    # 0.745, 0.783, 0.813: the class is emitted at update 5.
    assert post.update(onehot(2, 0.95)) is None
    assert post.probabilities[2] == pytest.approx(0.95 - 0.25 * 9 / 11)
    assert post.update(onehot(2, 0.95)) is None
    assert post.update(onehot(2, 0.95)) is Surgeme.PULL
    assert post.probabilities[2] == pytest.approx(0.95 - 0.25 * (9 / 11) ** 3)


def test_first_confident_step_emits_at_once():
    post = EmaThreshold()
    assert post.update(onehot(1, 0.9)) is Surgeme.PUSH  # the EMA starts at the first vector
    np.testing.assert_allclose(post.probabilities, onehot(1, 0.9))


def test_holds_the_last_class_while_unsure_then_switches():
    post = EmaThreshold(10, 0.8)
    for _ in range(5):
        post.update(onehot(0))
    assert post.emitted is Surgeme.POSITIONING
    seen = [post.update(np.full(5, 0.2)) for _ in range(30)]  # uniform: nobody near 0.8
    assert all(s is Surgeme.POSITIONING for s in seen)
    switch = [post.update(onehot(3)) for _ in range(30)]
    first = switch.index(Surgeme.HAND_OFF)
    assert all(s is Surgeme.POSITIONING for s in switch[:first]) and all(s is Surgeme.HAND_OFF for s in switch[first:])
    # from ema[3] = 0.2, one-hot input: 1 - 0.8 (9/11)^n >= 0.8 first at n = 7 (0-based index 6)
    assert first == 6


def test_a_single_spike_does_not_switch():
    post = EmaThreshold(10, 0.8)
    for _ in range(20):
        post.update(onehot(4))
    assert post.update(onehot(1)) is Surgeme.OTHER
    assert post.update(onehot(4)) is Surgeme.OTHER


def test_bad_parameters_and_vectors_are_refused():
    with pytest.raises(ValueError):
        EmaThreshold(0, 0.8)
    with pytest.raises(ValueError):
        EmaThreshold(10, 1.5)
    with pytest.raises(ValueError, match="finite"):
        EmaThreshold().update(np.array([np.nan, 0, 0, 0, 1.0]))


@pytest.fixture(scope="module")
def model() -> SurgemeTransformer:
    torch.manual_seed(7)
    rng = np.random.default_rng(7)
    return SurgemeTransformer(normalisation=Normalisation(rng.normal(size=28), np.full(28, 0.5))).eval()


def test_classifier_is_a_surgeme_source_and_undecided_before_a_full_window(model):
    online = OnlineSurgemeClassifier(model, PostConfig(threshold=0.2))  # low threshold: emits on the first window
    source: SurgemeSource = online
    rng = np.random.default_rng(0)
    for k in range(59):
        online.push(k * 0.05, rng.normal(size=28))
        assert source.current(k * 0.05) is None and online.last_probabilities is None
    online.push(59 * 0.05, rng.normal(size=28))
    assert isinstance(source.current(59 * 0.05), Surgeme)


def test_samples_on_the_20hz_grid_when_called_every_millisecond(model):
    online = OnlineSurgemeClassifier(model)
    calls = np.arange(0, 1000) * 1e-3  # 1 s of 1 kHz ticks
    for now in calls:
        online.push(float(now), np.zeros(28))
    assert online.samples == 20
    with pytest.raises(ValueError, match="backwards"):
        online.push(0.5, np.zeros(28))


def test_a_tick_just_before_a_grid_point_takes_it_once(model):
    """Wall-clock ticks land anywhere: one 0.5 us before the grid point 0.05 s takes that
    slot, and the next tick, 1 ms later, is not due (the next slot is 0.10 s)."""
    online = OnlineSurgemeClassifier(model)
    assert online.take_slot(0.0)
    assert online.take_slot(0.05 - 0.5e-6)
    assert not online.take_slot(0.051)
    assert not online.take_slot(0.0999)
    assert online.take_slot(0.1)


def test_non_finite_samples_are_counted_and_skipped(model):
    online = OnlineSurgemeClassifier(model)
    online.push(0.0, np.full(28, np.inf))
    online.push(0.05, np.zeros(28))
    assert online.rejects["non_finite"] == 1 and online.samples == 1


def test_a_silence_restarts_the_window_but_holds_the_class(model):
    online = OnlineSurgemeClassifier(model, PostConfig(threshold=0.2))
    rng = np.random.default_rng(1)
    for k in range(60):
        online.push(k * 0.05, rng.normal(size=28))
    held = online.current(3.0)
    assert held is not None
    restart = 60 * 0.05 + (MAX_GAP_STEPS + 1) * 0.05
    online.push(restart, rng.normal(size=28))
    assert online.rejects["gap_restart"] == 1
    before = online.last_probabilities.copy()
    for k in range(1, 59):  # 59 new samples: still not a full window, nothing classified
        online.push(restart + k * 0.05, rng.normal(size=28))
    np.testing.assert_array_equal(online.last_probabilities, before)
    assert online.current(restart) is held


@dataclass
class Motion:
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    gripper_angle: float


def test_online_stream_matches_the_batch_evaluation(model):
    """The controller path (trace, ring buffer, EMA) equals the offline evaluation, step by step."""
    rng = np.random.default_rng(2)
    steps = 150
    kin = rng.normal(size=(steps, 76)) * 2
    rec = Recording("Synthetic_A001", "A", "001", kin, np.zeros(steps, dtype=int), np.arange(steps))
    offline = predict_recording(model, rec, [PostConfig(ema_window=10, threshold=0.3)])
    online = OnlineSurgemeClassifier(model, PostConfig(ema_window=10, threshold=0.3))
    held = []
    for k in range(steps):
        f = rec.features[k]
        devices = [Motion(f[7 * d:7 * d + 3], f[7 * d + 3:7 * d + 6], f[7 * d + 6]) for d in range(4)]
        online.update(k * 0.05, *devices)
        if k >= 59:
            s = online.current(k * 0.05)
            held.append(UNDECIDED if s is None else int(s))
            batch = model.probabilities(rec.features[k - 59:k + 1])
            np.testing.assert_allclose(online.last_probabilities, batch, rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(held, offline.post["ema"])
