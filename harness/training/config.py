"""The training configuration (`TrainConfig`), apart from the trainer: `ciac-harness train`'s
parser shows its defaults without loading torch. The choices behind each field are in
`harness.training.trainer`'s docstring."""
from __future__ import annotations

from dataclasses import dataclass, field

from controller.recognition.architecture import Architecture


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 30
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 0.01
    stride: int = 3
    class_weighting: bool = True
    label_smoothing: float = 0.05
    gain_sigma: float = 0.1
    noise_sigma: float = 0.05
    seed: int = 0
    threads: int = 1
    #: share of the training users (or recordings) held out to choose the epoch; 0: none, keep the last epoch
    validation_fraction: float = 0.2
    architecture: Architecture = field(default_factory=Architecture)
