"""Training the surgeme Transformer on recordings: seeded, deterministic on the CPU.

Choices beyond the paper, aimed at its held-out accuracy (JIGSAWS LOUO 77.67 % / 76.72 %,
STITCHES 5-fold 81.19 %), each a `TrainConfig` field:
- a window is labelled by its last step (the online classifier names the present);
- windows at a `stride` of 3 steps, with a fresh random phase every epoch, so an epoch
  costs a third while every window is still seen (neighbours overlap 57/60 anyway);
- class weights of 1/sqrt(frequency): Push and Hand-off are short and rare next to
  Other, and plain cross-entropy would starve them, but full inverse weighting
  over-predicts them;
- label smoothing 0.05 and dropout 0.1: JIGSAWS annotations put boundaries by eye,
  so targets near them are soft anyway; this also keeps the softmax from saturating,
  which the EMA + 0.8 threshold relies on to tell confident from unsure;
- augmentation per window: a random gain per feature (N(1, 0.1): surgeons differ in
  speed) and Gaussian noise of 0.05 training standard deviations;
- AdamW (weight decay 0.01), one warm-up epoch, then cosine decay; gradient clipping;
- the epoch is chosen, not fixed: `inner_split` holds out a fifth of the training users
  (of the recordings, if there is one user), the model trains on the rest for up to
  `epochs`, and the weights of the epoch with the best raw validation accuracy are kept.
  Raw, not post-filter, accuracy: the filters are post-processing only, so one model per
  fold serves every filter and their accuracies compare like with like.
Normalisation statistics come from the training recordings only, the surgeme grammar
(`SurgemeGrammar`) from all labels of the recordings given (training and validation). One torch thread by
default (results depend on the thread count): on this 2-core machine a batch-64 step
took 120 ms with one thread, 88 ms with two while the second core was free, and 1.4 s
with two while another process held it. `--threads 2` pays off on an idle machine.
"""
from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from controller.recognition.features import WINDOW_STEPS, Normalisation, window_end_indices
from controller.recognition.grammar import SurgemeGrammar
from controller.recognition.model import SurgemeTransformer
from controller.surgeme import Surgeme
from harness.datasets import Recording
from harness.training.config import TrainConfig
from harness.training.evaluation import raw_accuracy
from harness.training.folds import inner_split

_GRAD_CLIP = 1.0


@dataclass(frozen=True)
class Trained:
    """A trained model and how its epoch was chosen (`by` None: no validation, the last epoch)."""

    model: SurgemeTransformer
    epoch: int
    by: str | None
    validation: tuple[str, ...]
    validation_accuracy: tuple[float, ...]


class WindowBank:
    """All (window, label) pairs of some recordings, gathered on demand from one array."""

    def __init__(self, recordings: Sequence[Recording], window: int = WINDOW_STEPS) -> None:
        self.window = window
        features, ends, phase = [], [], []
        offset = 0
        for rec in recordings:
            local = window_end_indices(rec.steps, window)
            features.append(rec.features.astype(np.float32))
            ends.append(local + offset)
            phase.append(local)
            offset += len(rec)
        if not ends or sum(len(e) for e in ends) == 0:
            raise ValueError(f"no recording has {window} consecutive labelled steps")
        self.features = np.concatenate(features)
        self.ends = np.concatenate(ends)
        self._phase = np.concatenate(phase)
        self.labels = np.concatenate([rec.labels for rec in recordings])[self.ends]

    def __len__(self) -> int:
        return len(self.ends)

    def epoch(self, stride: int, rng: np.random.Generator) -> np.ndarray:
        """Positions into `ends` of one epoch: a random stride phase, shuffled."""
        chosen = np.flatnonzero(self._phase % stride == rng.integers(stride))
        return chosen[rng.permutation(len(chosen))]

    def batch(self, positions: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        ends = self.ends[positions]
        rows = ends[:, None] - np.arange(self.window - 1, -1, -1)[None, :]
        return torch.from_numpy(self.features[rows]), torch.from_numpy(self.labels[positions])


def class_weights(labels: np.ndarray) -> torch.Tensor:
    """1/sqrt(frequency) per class (1 for a class absent from training)."""
    counts = np.bincount(labels, minlength=len(Surgeme)).astype(np.float64)
    weights = np.ones(len(Surgeme))
    present = counts > 0
    weights[present] = np.sqrt(counts[present].sum() / (present.sum() * counts[present]))
    return torch.tensor(weights, dtype=torch.float32)


def network_prior(labels: np.ndarray, class_weighting: bool) -> np.ndarray:
    """The class prior the softmax is trained towards: frequency (counts + 1) times the loss weight."""
    counts = np.bincount(labels, minlength=len(Surgeme)) + 1.0
    weights = class_weights(labels).numpy() if class_weighting else np.ones(len(Surgeme))
    prior = counts * weights
    return prior / prior.sum()


@contextmanager
def deterministic(seed: int, threads: int) -> Iterator[np.random.Generator]:
    """Seeded torch and numpy, deterministic kernels, a fixed thread count; restored after."""
    previous = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(seed)
    try:
        yield np.random.default_rng(seed)
    finally:
        torch.set_num_threads(previous[0])
        torch.use_deterministic_algorithms(previous[1])


def train_model(recordings: Sequence[Recording], config: TrainConfig, strategy: int | None,
                on_epoch: Callable[[int, float, float | None], None] | None = None) -> Trained:
    """A model trained on `recordings`, epoch chosen on an inner validation split of them.

    `on_epoch(epoch, mean_loss, validation_accuracy or None)` after each epoch.
    """
    if config.validation_fraction:
        split = inner_split(recordings, config.validation_fraction, config.seed)
        train, validation, by = split.train, split.validation, split.by
    else:
        train, validation, by = tuple(recordings), (), None
    with deterministic(config.seed, config.threads) as rng:
        norm = Normalisation.fit(rec.features for rec in train)
        model = SurgemeTransformer(config.architecture, norm, strategy=strategy)
        bank = WindowBank(train, model.window)
        model.grammar = SurgemeGrammar.estimate(((r.labels, r.steps) for r in recordings),
                                                network_prior(bank.labels, config.class_weighting), model.rate_hz)
        weight = class_weights(bank.labels) if config.class_weighting else None
        loss_fn = nn.CrossEntropyLoss(weight=weight, label_smoothing=config.label_smoothing)
        optimiser = torch.optim.AdamW(model.parameters(), lr=config.learning_rate,
                                      weight_decay=config.weight_decay)
        per_epoch = math.ceil(len(bank) / config.stride / config.batch_size)
        schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, _warmup_cosine(per_epoch, config.epochs * per_epoch))
        noise_scale = torch.tensor(norm.std * config.noise_sigma, dtype=torch.float32)
        scores: list[float] = []
        best_state, best_epoch = None, config.epochs
        for epoch in range(1, config.epochs + 1):
            model.train()
            total, seen = 0.0, 0
            order = bank.epoch(config.stride, rng)
            for start in range(0, len(order), config.batch_size):
                x, y = bank.batch(order[start:start + config.batch_size])
                x = _augment(x, config.gain_sigma, noise_scale)
                loss = loss_fn(model(x), y)
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), _GRAD_CLIP)
                optimiser.step()
                schedule.step()
                total += float(loss.detach()) * len(y)
                seen += len(y)
            score = None
            if validation:
                score = raw_accuracy(model, validation, config.stride)
                if not scores or score > max(scores):
                    best_state, best_epoch = copy.deepcopy(model.state_dict()), epoch
                scores.append(score)
            if on_epoch is not None:
                on_epoch(epoch, total / max(seen, 1), score)
        if best_state is not None:
            model.load_state_dict(best_state)
    return Trained(model.eval(), best_epoch, by, tuple(r.name for r in validation), tuple(scores))


def _augment(x: torch.Tensor, gain_sigma: float, noise_scale: torch.Tensor) -> torch.Tensor:
    gain = 1.0 + gain_sigma * torch.randn(x.shape[0], 1, x.shape[2])
    return x * gain + torch.randn_like(x) * noise_scale


def _warmup_cosine(warmup: int, total: int) -> Callable[[int], float]:
    def factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, (step - warmup) / max(1, total - warmup))))
    return factor
