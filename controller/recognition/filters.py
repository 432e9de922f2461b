"""The online post-processing after the Transformer: the paper's EMA + threshold, or the grammar HMM.

Both take one softmax per 20 Hz step and hold the last emitted class (None before the
first); `PostConfig` says which and with what parameters, and `build_post_filter`
makes it. `PostConfig` is a strict pydantic model so that a bench file's recogniser
section can embed it as it is.

EMA (paper): an exponential moving average over the class probabilities with a window
of N = 10 steps, and a class is emitted only when the averaged maximum reaches 0.8. The
EMA is the usual span-N form,
    ema_0 = p_0,   ema_k = ema_{k-1} + alpha (p_k - ema_{k-1}),   alpha = 2 / (N + 1),
so the newest step weighs alpha = 0.18 and one N steps older (1 - alpha)^N = 0.13 of that.
The grammar filter is in `controller.recognition.grammar`.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from controller.recognition.grammar import GrammarFilter, SurgemeGrammar
from controller.recognition.post_kinds import PostKind
from controller.surgeme import Surgeme

class PostFilter(Protocol):
    """One softmax in per step, the held class out."""

    emitted: Surgeme | None

    def update(self, probabilities: np.ndarray) -> Surgeme | None: ...


class EmaThreshold:
    """The paper's post-processing: feed one probability vector per step, read the emitted class."""

    def __init__(self, ema_window: int = 10, threshold: float = 0.8) -> None:
        if ema_window < 1:
            raise ValueError(f"ema_window must be >= 1, got {ema_window}")
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {threshold}")
        self.alpha = 2.0 / (ema_window + 1)
        self.threshold = threshold
        self.probabilities: np.ndarray | None = None
        self.emitted: Surgeme | None = None

    def update(self, probabilities: np.ndarray) -> Surgeme | None:
        p = np.asarray(probabilities, dtype=np.float64)
        if p.shape != (len(Surgeme),) or not np.isfinite(p).all():
            raise ValueError(f"probabilities must be {len(Surgeme)} finite numbers, got {p!r}")
        if self.probabilities is None:
            self.probabilities = p.copy()
        else:
            self.probabilities += self.alpha * (p - self.probabilities)
        best = int(np.argmax(self.probabilities))
        if self.probabilities[best] >= self.threshold:
            self.emitted = Surgeme(best)
        return self.emitted


class PostConfig(BaseModel):
    """Which filter and its parameters; `ema_window` is the EMA's, the last three the grammar filter's."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    kind: PostKind = "ema"
    threshold: float = Field(0.8, ge=0.0, le=1.0, description="posterior (or EMA) a class must reach to be emitted")
    ema_window: int = Field(10, ge=1, description="EMA span N in 20 Hz steps")
    evidence_weight: float = Field(0.5, gt=0.0, le=1.0, description="exponent on the scaled likelihood")
    leak: float = Field(1e-3, ge=0.0, lt=1.0, description="per-step probability of a change never seen in training")
    hold_steps: int = Field(10, ge=1, description="steps at the threshold before a forbidden change is emitted")


def build_post_filter(config: PostConfig, grammar: SurgemeGrammar | None) -> PostFilter:
    """The filter of `config`; the grammar filter needs the grammar of the model file."""
    if config.kind == "ema":
        return EmaThreshold(config.ema_window, config.threshold)
    if grammar is None:
        raise ValueError("the grammar filter needs a model file that carries a grammar (written by `train`)")
    return GrammarFilter(grammar, config.threshold, config.evidence_weight, config.leak, config.hold_steps)
