"""Cross-validation: train one model per fold, score its held-out recordings under every filter, pool the results.

Each fold's model is saved as `fold-<i>.srm` in the output folder (a complete model
file with the grammar of its training labels, loadable by the controller), so any fold
can be re-evaluated or deployed. The epoch of each fold is chosen on an inner
validation split of that fold's training recordings (`train_model`), never on its test.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from controller.recognition.filters import PostConfig
from controller.recognition.model import save_model
from harness.jobs import Backend, Job, run_jobs
from harness.training.config import TrainConfig
from harness.training.evaluation import RecordingResult, predict_recording, summarise
from harness.training.folds import Fold
from harness.training.trainer import Trained, train_model


def selection_record(trained: Trained) -> dict[str, Any]:
    """How a model's epoch was chosen, for reports and the model file's metadata."""
    return {"epoch": trained.epoch, "selected_by": trained.by, "validation": list(trained.validation),
            "validation_accuracy_raw": list(trained.validation_accuracy)}


def train_fold(fold: Fold, config: TrainConfig, strategy: int, out_dir: Path,
               posts: Sequence[PostConfig] = (PostConfig(),),
               on_epoch: Callable[[int, float, float | None], None] | None = None,
               ) -> tuple[dict[str, Any], list[RecordingResult]]:
    """One fold: train, save `fold-<i>.srm`, score the held-out recordings; (summary, results)."""
    trained = train_model(fold.train, config, strategy, on_epoch)
    path = out_dir / f"fold-{fold.index}.srm"
    selection = selection_record(trained)
    save_model(trained.model, path, {"fold": fold.index, "held_out": fold.name,
                                     "train": [r.name for r in fold.train], "config": asdict(config), **selection})
    results = [predict_recording(trained.model, r, posts) for r in fold.test]
    summary = {"fold": fold.index, "held_out": fold.name, "test": [r.name for r in fold.test],
               "model": str(path), **selection, **summarise(results)}
    return summary, results


def fold_job(payload: tuple[Fold, TrainConfig, int, str, list[PostConfig]]) -> dict[str, Any]:
    """`train_fold` as a job of `harness.jobs` (its result JSON-able: the results as dicts)."""
    fold, config, strategy, out_dir, posts = payload
    summary, results = train_fold(fold, config, strategy, Path(out_dir), posts)
    return {"summary": summary, "results": [asdict(r) for r in results]}


def pool_folds(outcomes: Sequence[tuple[dict[str, Any], list[RecordingResult]]],
               kinds: Sequence[str]) -> dict[str, Any]:
    """Per-fold summaries and the pooled summary (with fold means) of every fold's outcome."""
    per_fold = [summary for summary, _ in outcomes]
    overall = summarise([r for _, results in outcomes for r in results])
    scored = [f for f in per_fold if f["windows"]]
    for kind in ("raw", *kinds):
        key = f"accuracy_{kind}"
        overall[f"fold_mean_{key}"] = float(np.mean([f[key] for f in scored])) if scored else None
    return {"per_fold": per_fold, "overall": overall}


def run_folds(folds: Sequence[Fold], config: TrainConfig, strategy: int, out_dir: Path,
              posts: Sequence[PostConfig] = (PostConfig(),),
              on_epoch: Callable[[Fold, int, float, float | None], None] | None = None) -> dict[str, Any]:
    """Every fold in turn in this process (see `pool_folds`); `parallel_folds` spreads them."""
    out_dir.mkdir(parents=True, exist_ok=True)
    outcomes = [train_fold(fold, config, strategy, out_dir, posts,
                           None if on_epoch is None else (lambda e, loss, acc, f=fold: on_epoch(f, e, loss, acc)))
                for fold in folds]
    return pool_folds(outcomes, [p.kind for p in posts])


def parallel_folds(folds: Sequence[Fold], config: TrainConfig, strategy: int, out_dir: Path,
                   posts: Sequence[PostConfig], backend: Backend) -> dict[str, Any]:
    """`run_folds`' figures with one job per fold on `backend` (the workers write the fold
    models into `out_dir` themselves, so on a cluster it must be a shared folder)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [Job(f"fold-{f.index}-of-{len(folds)}", (f, config, strategy, str(out_dir), list(posts)),
                seed=config.seed, rerun="the same train command with --jobs 1 (trains every fold in turn)")
            for f in folds]
    outcomes = [(o["summary"], [RecordingResult(**r) for r in o["results"]])
                for o in run_jobs(fold_job, jobs, backend)]
    return pool_folds(outcomes, [p.kind for p in posts])
