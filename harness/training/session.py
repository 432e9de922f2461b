"""The bodies of `ciac-harness train` (cross-validated training) and `ciac-harness evaluate` (a trained model);
their parsers are in `harness.commands.train`.

train: `--dataset jigsaws:PATH|stitches:PATH --strategy 1|2 --folds 5|louo --epochs E
--out DIR [--post ema,grammar] [--seed S] [--json FILE]`. Writes one model per fold
(`fold-<i>.srm`, with the grammar of its training labels), `confusion.png` and
`report.json` to DIR (and the JSON also to --json), prints a table of per-fold and
overall accuracy, raw and after each filter of `--post` (both by default: the filters
are post-processing only, so one training run scores both on the same fold models),
the epoch chosen per fold on its inner validation split (up to E), and the recall per
class. `--final` also trains on every recording and writes DIR/model.srm, the model to
deploy.

evaluate: `--model FILE --dataset SPEC [--post ema|grammar|ema,grammar] [--out DIR]
[--json FILE]` scores a model file on a dataset (label strategy from the model unless
--strategy is given; `grammar` needs a model file that carries one).

`--jobs N` or `--cluster ADDRESS|local[:N]` trains the folds in parallel, one fold per job
(`harness.jobs`), with the same models and figures as one after the other; the workers
write the fold models into --out themselves, so on a cluster it must be a shared folder.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from controller.recognition.architecture import Architecture
from controller.recognition.features import RATE_HZ, WINDOW_STEPS, window_end_indices
from controller.recognition.filters import PostConfig
from controller.recognition.post_kinds import POST_KINDS
from controller.recognition.model import save_model
from harness.atomic import write_atomic
from harness.cli_types import load_model_flag
from harness.datasets import DatasetError, Recording
from harness.exit_status import BadInput, ExitStatus
from harness.jobs import Backend, JobsFailed
from harness.training.config import TrainConfig
from harness.training.crossval import parallel_folds, run_folds, selection_record
from harness.training.data import load_dataset
from harness.training.evaluation import predict_recording, summarise
from harness.training.folds import Fold, inner_split, kfold, leave_one_user_out
from harness.training.report import TITLES, confusion_png, recall_table, results_table
from harness.training.trainer import train_model


def _posts(args: argparse.Namespace) -> list[PostConfig]:
    kinds = args.post.split(",")
    if not kinds or any(k not in POST_KINDS for k in kinds) or len(set(kinds)) != len(kinds):
        raise BadInput(f"--post must be a comma-separated list of {', '.join(POST_KINDS)}, got {args.post!r}")
    return [PostConfig(kind=kind, ema_window=args.ema_window, threshold=args.threshold) for kind in kinds]


def _config(args: argparse.Namespace) -> TrainConfig:
    """The training configuration from checked flags."""
    try:
        architecture = Architecture(heads=args.heads)
    except ValueError as exc:
        raise BadInput(f"--heads: {exc}") from None
    return TrainConfig(epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr, stride=args.stride,
                       class_weighting=not args.no_class_weights, seed=args.seed, threads=args.threads,
                       validation_fraction=args.validation_fraction, architecture=architecture)


def _load(spec: str, strategy: int) -> tuple[list[Recording], list[str]]:
    try:
        return load_dataset(spec, strategy)
    except (DatasetError, ValueError) as exc:
        raise BadInput(f"--dataset: {exc}") from None


def _trainable(recordings: list[Recording]) -> list[Recording]:
    """Refuse recordings without one full window: any fold or validation part could end up with none."""
    short = [r.name for r in recordings if not len(window_end_indices(r.steps, WINDOW_STEPS))]
    if short:
        raise BadInput(f"--dataset: {len(short)} recordings have no full {WINDOW_STEPS}-step window "
                       f"({WINDOW_STEPS / RATE_HZ:g} s at {RATE_HZ:g} Hz), e.g. {short[0]}")
    return recordings


def _folds(args: argparse.Namespace, recordings: list[Recording]) -> list[Fold]:
    try:
        if args.folds == "louo":
            return leave_one_user_out(recordings)
        if not args.folds.isdigit() or int(args.folds) < 2:
            raise ValueError(f"expected an integer >= 2 or 'louo', got {args.folds!r}")
        return kfold(recordings, int(args.folds), args.seed)
    except ValueError as exc:
        raise BadInput(f"--folds: {exc}") from None


def _check_validation(folds: list[Fold], fraction: float, seed: int) -> None:
    """Each fold's training part must split for epoch selection (two users or two recordings at least)."""
    if not fraction:
        return
    for fold in folds:
        try:
            inner_split(fold.train, fraction, seed)
        except ValueError as exc:
            raise BadInput(f"--validation-fraction: fold {fold.index} ({fold.name}): {exc}; "
                           f"use more recordings or --validation-fraction 0") from None


def run_train(args: argparse.Namespace) -> int:
    console, errors = Console(), Console(stderr=True)
    config, posts = _config(args), _posts(args)
    kinds = [p.kind for p in posts]
    recordings, skipped = _load(args.dataset, args.strategy)
    folds = _folds(args, _trainable(recordings))
    _check_validation(folds, config.validation_fraction, config.seed)
    backend = Backend.from_args(args)
    for name in skipped:
        errors.print(f"[yellow]skipped[/yellow] {name}: no transcription")
    in_process = backend == Backend()
    if not in_process:  # the job runner's bar counts folds; the one below the final model's epochs
        try:
            result = parallel_folds(folds, config, args.strategy, args.out, posts, backend)
        except JobsFailed:
            return ExitStatus.FAILED
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TimeRemainingColumn(), console=errors)
    total = config.epochs * (len(folds) * in_process + int(args.final))
    with progress:
        task = progress.add_task("training", total=total)

        def on_epoch(label: str, epoch: int, loss: float, accuracy: float | None) -> None:
            score = "" if accuracy is None else f" validation {100 * accuracy:.1f} %"
            progress.update(task, advance=1, description=f"{label} epoch {epoch}/{config.epochs} loss {loss:.3f}{score}")

        if in_process:
            result = run_folds(folds, config, args.strategy, args.out, posts,
                               on_epoch=lambda f, e, loss, acc: on_epoch(f"fold {f.index}/{len(folds)} ({f.name})",
                                                                          e, loss, acc))
        final = None
        if args.final:
            trained = train_model(recordings, config, args.strategy,
                                  lambda e, loss, acc: on_epoch("all recordings", e, loss, acc))
            final = {"model": str(args.out / "model.srm"), **selection_record(trained)}
            save_model(trained.model, args.out / "model.srm",
                       {"train": [r.name for r in recordings], "config": asdict(config), **selection_record(trained)})
    png = args.out / "confusion.png"
    title = f"{args.dataset}, strategy {args.strategy}, folds {args.folds}"
    confusion_png(result["overall"], kinds, png, title)
    report: dict[str, Any] = {
        "command": "train", "dataset": args.dataset, "strategy": args.strategy, "folds": args.folds,
        "recordings": len(recordings), "users": sorted({r.user for r in recordings}), "skipped": skipped,
        "config": asdict(config), "post": {p.kind: p.model_dump() for p in posts},
        **result, "confusion_png": str(png), "final": final,
    }
    rows = [(f"{f['fold']}: {f['held_out']}", f) for f in result["per_fold"]] + [("overall (pooled)", result["overall"])]
    console.print(results_table(title, rows, kinds, epochs=True))
    o = result["overall"]
    console.print(recall_table("recall per class (pooled)", o, kinds))
    means = ", ".join(f"{TITLES[k]} {100 * o[f'fold_mean_accuracy_{k}']:.2f} %" for k in ("raw", *kinds))
    console.print(f"fold means: {means}; chosen epochs {[f['epoch'] for f in result['per_fold']]}   figure: {png}")
    _write_json(report, args.out / "report.json", args.json)
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    console, errors = Console(), Console(stderr=True)
    posts = _posts(args)
    kinds = [p.kind for p in posts]
    model = load_model_flag(args.model)
    if "grammar" in kinds and model.grammar is None:
        raise BadInput(f"--post grammar: {args.model} carries no grammar (a model written by `train` does)")
    strategy = args.strategy or model.strategy or 2
    recordings, skipped = _load(args.dataset, strategy)
    for name in skipped:
        errors.print(f"[yellow]skipped[/yellow] {name}: no transcription")
    results = [predict_recording(model, r, posts) for r in recordings]
    per_recording = [(r.name, summarise([r])) for r in results if len(r.truth)]
    overall = summarise(results)
    console.print(results_table(f"{args.model} on {args.dataset}, strategy {strategy}",
                                per_recording + [("overall (pooled)", overall)], kinds))
    console.print(recall_table("recall per class (pooled)", overall, kinds))
    report: dict[str, Any] = {"command": "evaluate", "model": str(args.model), "dataset": args.dataset,
                              "strategy": strategy, "skipped": skipped, "post": {p.kind: p.model_dump() for p in posts},
                              "overall": overall, "per_recording": [{"name": n, **s} for n, s in per_recording]}
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        report["confusion_png"] = str(args.out / "confusion.png")
        confusion_png(overall, kinds, args.out / "confusion.png", f"{args.model.name} on {args.dataset}")
    _write_json(report, *(p for p in (args.json,) if p is not None))
    return 0


def _write_json(report: dict[str, Any], *paths: Path) -> None:
    text = json.dumps(report, indent=2)
    for path in paths:
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, (text + "\n").encode())
