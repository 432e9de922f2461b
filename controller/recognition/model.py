"""The paper's surgeme classifier and its self-describing model file.

Network (paper, Sec. "Gesture Recognition Algorithm"): input projection of the 28
features, two Transformer encoder blocks (heads configurable, 4 by default), pooling,
two fully connected layers of 64 units and a softmax over the five surgemes.
Choices the paper leaves open, and why:
- a learned positional embedding: attention alone is order-blind, and a 3 s window has
  a fixed length, so one vector per step is the simplest order signal;
- pooling concatenates the mean over the window (context) with the last step's token
  (the present): a window is labelled by its last step, because online the classifier
  names what is happening now from the past 3 s;
- dropout on the residual branches, the feed-forward layers and the head, but not on
  the attention weights: on the CPU, attention dropout sends training off the fused
  attention kernel: a batch-64 training step took 150 ms with it, 120 ms without, here;
- z-scoring (statistics fitted on training data, stored in the file) and clipping to
  +-CLIP_SIGMA happen inside `forward`, so callers feed raw SI features.

A model file is: MAGIC, a little-endian uint32 header length, a UTF-8 JSON header
(format, version, feature order, normalisation, classes, strategy, window, rate,
architecture, the surgeme grammar of the training labels or null, the SHA-256 of the
weights, free metadata), then the `torch.save`d state dict. `read_header` checks it all
(`ModelHeader`: no key missing or extra, numbers finite and in range, the weights' hash)
and refuses with one line naming the file and what is wrong, so a corrupted or
hand-edited file never drives the robot. `load_model` needs only this module, so the
controller runs a model without any training code. Version 1 files (no hash, no
grammar) are refused; `python -m harness.training.upgrade` re-writes their header.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import struct
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from torch import nn

from controller.recognition.architecture import Architecture
from controller.recognition.features import (
    CLIP_SIGMA, FEATURE_NAMES, N_FEATURES, RATE_HZ, WINDOW_STEPS, Normalisation,
)
from controller.recognition.grammar import N_CLASSES, PRIOR_SUM_TOLERANCE, SurgemeGrammar
from controller.surgeme import Surgeme

MAGIC = b"CIACSRM\n"
FORMAT = "ciac-surgeme-model"
FORMAT_VERSION = 2
CLASSES: tuple[str, ...] = tuple(s.label for s in Surgeme)
#: The controller ticks at 1 kHz: a model cannot sample faster than that.
MAX_RATE_HZ = 1000.0


class ModelFileError(ValueError):
    """A model file that is not one, is of another version, or disagrees with this code."""


class SurgemeTransformer(nn.Module):
    """Raw (B, window, 28) features -> (B, 5) logits; `probabilities` for numpy callers."""

    def __init__(self, architecture: Architecture = Architecture(),
                 normalisation: Normalisation | None = None, *, strategy: int | None = None,
                 window: int = WINDOW_STEPS, rate_hz: float = RATE_HZ,
                 grammar: SurgemeGrammar | None = None) -> None:
        super().__init__()
        self.architecture = architecture
        self.normalisation = normalisation or Normalisation.identity()
        self.strategy = strategy
        self.window = window
        self.rate_hz = rate_hz
        self.grammar = grammar  # the training labels' surgeme grammar, for the grammar filter
        a = architecture
        self.register_buffer("mean", torch.tensor(self.normalisation.mean, dtype=torch.float32), persistent=False)
        self.register_buffer("std", torch.tensor(self.normalisation.std, dtype=torch.float32), persistent=False)
        self.input_projection = nn.Linear(N_FEATURES, a.d_model)
        self.position = nn.Parameter(torch.randn(1, window, a.d_model) * 0.02)
        block = nn.TransformerEncoderLayer(a.d_model, a.heads, a.feedforward, a.dropout, batch_first=True)
        block.self_attn.dropout = 0.0  # see the module docstring
        self.encoder = nn.TransformerEncoder(block, a.layers, enable_nested_tensor=False)
        self.head = nn.Sequential(
            nn.Linear(2 * a.d_model, a.hidden), nn.ReLU(), nn.Dropout(a.dropout),
            nn.Linear(a.hidden, a.hidden), nn.ReLU(), nn.Dropout(a.dropout),
            nn.Linear(a.hidden, len(CLASSES)),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = ((x - self.mean) / self.std).clamp(-CLIP_SIGMA, CLIP_SIGMA)
        h = self.encoder(self.input_projection(z) + self.position)
        return self.head(torch.cat([h.mean(dim=1), h[:, -1]], dim=1))

    def probabilities(self, windows: np.ndarray) -> np.ndarray:
        """Softmax of one (window, 28) or a batch (B, window, 28) of raw windows."""
        x = torch.as_tensor(windows, dtype=torch.float32)
        single = x.dim() == 2
        with torch.inference_mode():
            p = torch.softmax(self(x.unsqueeze(0) if single else x), dim=-1)
        return p[0].numpy() if single else p.numpy()

    def header(self, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        """The header's fields except the weights' hash (see `save_model`)."""
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "feature_names": list(FEATURE_NAMES), "classes": list(CLASSES),
            "normalisation": {"mean": self.normalisation.mean.tolist(), "std": self.normalisation.std.tolist(),
                              "clip_sigma": CLIP_SIGMA},
            "strategy": self.strategy, "window": self.window, "rate_hz": self.rate_hz,
            "architecture": asdict(self.architecture), "metadata": metadata or {},
            "grammar": None if self.grammar is None else self.grammar.to_header(),
        }


def save_model(model: SurgemeTransformer, path: str | os.PathLike[str],
               metadata: dict[str, Any] | None = None) -> None:
    """Write the model file (header + weights); `metadata` is any JSON-able training record."""
    weights = io.BytesIO()
    torch.save(model.state_dict(), weights)
    write_model_file(path, model.header(metadata), weights.getvalue())


def write_model_file(path: str | os.PathLike[str], header: dict[str, Any], weights: bytes) -> None:
    """Header (with the SHA-256 of `weights` added) and weights, written atomically."""
    text = json.dumps({**header, "weights_sha256": hashlib.sha256(weights).hexdigest()},
                      sort_keys=True, allow_nan=False).encode("utf-8")
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(MAGIC + struct.pack("<I", len(text)) + text + weights)
    tmp.replace(path)


def split_model_file(path: str | os.PathLike[str]) -> tuple[dict[str, Any], bytes]:
    """The JSON object and the weight bytes of a file with our magic, before any check of the header's fields."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read the model file ({exc.strerror or exc})") from exc
    start = len(MAGIC) + 4
    if not data.startswith(MAGIC) or len(data) < start:
        raise ModelFileError(f"{path}: not a C-IAC surgeme model file (bad magic)")
    (length,) = struct.unpack_from("<I", data, len(MAGIC))
    if start + length > len(data):
        raise ModelFileError(f"{path}: header length {length} runs past the end of the file ({len(data)} bytes)")
    try:
        header = json.loads(data[start:start + length].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: unreadable JSON header ({exc})") from exc
    if not isinstance(header, dict):
        raise ModelFileError(f"{path}: the header is a JSON {type(header).__name__}, not an object")
    return header, data[start + length:]


def read_header(path: str | os.PathLike[str]) -> tuple[dict[str, Any], bytes]:
    """The checked JSON header and the raw weight bytes of a model file (the pre-flight check of `--model`).

    Refuses, with a one-line `ModelFileError` naming the file, a file that is not ours, of
    another version, whose header has a key missing or extra or a value out of range or
    not finite, or whose weights do not match the header's SHA-256.
    """
    header, weights = split_model_file(path)
    if header.get("format") != FORMAT or header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{path}: format {header.get('format')!r} version {header.get('format_version')!r}, "
                             f"this code reads {FORMAT!r} version {FORMAT_VERSION}"
                             + (" (re-write the header: python -m harness.training.upgrade)"
                                if header.get("format") == FORMAT and header.get("format_version") == 1 else ""))
    try:
        ModelHeader.model_validate(header)
    except ValidationError as exc:
        raise ModelFileError(f"{path}: {_first_error(exc)}") from None
    digest = hashlib.sha256(weights).hexdigest()
    if digest != header["weights_sha256"]:
        raise ModelFileError(f"{path}: the weights' SHA-256 is {digest[:12]}..., the header says "
                             f"{header['weights_sha256'][:12]}...: the file is corrupted or was altered")
    return header, weights


def load_model(path: str | os.PathLike[str]) -> SurgemeTransformer:
    """The model of a file, in eval mode, ready for `OnlineSurgemeClassifier`."""
    header, weights = read_header(path)
    norm, grammar = header["normalisation"], header["grammar"]
    model = SurgemeTransformer(
        Architecture(**header["architecture"]), Normalisation(np.array(norm["mean"]), np.array(norm["std"])),
        strategy=header["strategy"], window=header["window"], rate_hz=float(header["rate_hz"]),
        grammar=None if grammar is None else SurgemeGrammar(np.array(grammar["counts"]),
                                                            np.array(grammar["class_prior"]),
                                                            float(grammar["rate_hz"])),
    )
    try:
        state = torch.load(io.BytesIO(weights), weights_only=True)
        model.load_state_dict(state)
    except Exception as exc:  # torch raises RuntimeError, pickle errors, EOFError...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFileError(f"{path}: weights do not load into the header's architecture ({first})") from exc
    return model.eval()


def _first_error(exc: ValidationError) -> str:
    """One line from pydantic's errors: where in the header, what is wrong, how many more."""
    errors = exc.errors()
    first = errors[0]
    where = ".".join(str(part) for part in first["loc"]) or "header"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"header field {where}: {first['msg']}{more}"


Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class NormalisationHeader(_Strict):
    mean: list[Finite] = Field(min_length=N_FEATURES, max_length=N_FEATURES)
    std: list[Positive] = Field(min_length=N_FEATURES, max_length=N_FEATURES)
    clip_sigma: Literal[CLIP_SIGMA]


class ArchitectureHeader(_Strict):
    d_model: int = Field(ge=1)
    heads: int = Field(ge=1)
    layers: int = Field(ge=1)
    feedforward: int = Field(ge=1)
    hidden: int = Field(ge=1)
    dropout: Finite = Field(ge=0.0, lt=1.0)

    @model_validator(mode="after")
    def _buildable(self) -> ArchitectureHeader:
        Architecture(**self.model_dump())  # its own rule (d_model a multiple of heads), as a ValueError
        return self


class GrammarHeader(_Strict):
    counts: list[list[Annotated[int, Field(ge=0)]]] = Field(min_length=N_CLASSES, max_length=N_CLASSES)
    class_prior: list[Positive] = Field(min_length=N_CLASSES, max_length=N_CLASSES)
    rate_hz: Positive

    @field_validator("counts")
    @classmethod
    def _square(cls, counts: list[list[int]]) -> list[list[int]]:
        if any(len(row) != N_CLASSES for row in counts):
            raise ValueError(f"must be {N_CLASSES} rows of {N_CLASSES} counts")
        return counts

    @field_validator("class_prior")
    @classmethod
    def _a_distribution(cls, prior: list[float]) -> list[float]:
        if abs(sum(prior) - 1.0) > PRIOR_SUM_TOLERANCE:
            raise ValueError(f"must sum to 1, sums to {sum(prior)}")
        return prior


class ModelHeader(_Strict):
    """Every key of a version-2 header, none more; ranges and finiteness checked."""

    format: Literal[FORMAT]
    format_version: Literal[FORMAT_VERSION]
    feature_names: list[str]
    classes: list[str]
    normalisation: NormalisationHeader
    strategy: Literal[1, 2] | None
    window: int = Field(ge=1)
    rate_hz: Positive = Field(le=MAX_RATE_HZ)
    architecture: ArchitectureHeader
    grammar: GrammarHeader | None
    weights_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    metadata: dict[str, Any]

    @field_validator("feature_names")
    @classmethod
    def _our_features(cls, names: list[str]) -> list[str]:
        if tuple(names) != FEATURE_NAMES:
            raise ValueError("feature order differs from controller.recognition.features.FEATURE_NAMES")
        return names

    @field_validator("classes")
    @classmethod
    def _our_classes(cls, classes: list[str]) -> list[str]:
        if tuple(classes) != CLASSES:
            raise ValueError(f"classes differ from {list(CLASSES)}")
        return classes

    @model_validator(mode="after")
    def _grammar_at_model_rate(self) -> ModelHeader:
        if self.grammar is not None and self.grammar.rate_hz != self.rate_hz:
            raise ValueError(f"grammar rate {self.grammar.rate_hz} Hz differs from the model's {self.rate_hz} Hz")
        return self
