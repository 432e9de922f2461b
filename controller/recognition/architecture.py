"""The network's shape, apart from the network: the CLI's parser reads its defaults
(`train --heads`) without loading torch, which `controller.recognition.model` needs."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Architecture:
    """Hyperparameters that fix the network's shape (stored in the model file)."""

    d_model: int = 64
    heads: int = 4
    layers: int = 2
    feedforward: int = 128
    hidden: int = 64
    dropout: float = 0.1

    def __post_init__(self) -> None:
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} must be a multiple of heads {self.heads}")
