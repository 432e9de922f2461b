"""`ciac-harness train` (cross-validated training) and `ciac-harness evaluate` (a trained model):
the parsers; the bodies are in `harness.training.session`, imported when a command runs.

Every numeric flag is checked by its argparse type (`harness.cli_types`) before anything is read or written.
"""
from __future__ import annotations

import argparse

from controller.recognition.architecture import Architecture
from controller.recognition.post_kinds import POST_KINDS
from harness.cli_defaults import CLUSTER_HELP
from harness.cli_types import (
    fraction_below_one, model_file, non_negative_int, output_file, output_folder, positive_float, positive_int,
    unit_interval,
)
from harness.training.config import TrainConfig

DEFAULTS = TrainConfig()


def register(subparsers: argparse._SubParsersAction) -> None:
    train = subparsers.add_parser("train", help="cross-validated training of the surgeme Transformer")
    train.add_argument("--dataset", required=True, help="jigsaws:TASK_FOLDER or stitches:FOLDER")
    train.add_argument("--strategy", type=int, choices=(1, 2), default=2, help="label strategy (paper, Table I)")
    train.add_argument("--folds", default="5", help="k >= 2 (whole recordings) or 'louo' (leave one user out)")
    train.add_argument("--epochs", type=positive_int, default=DEFAULTS.epochs,
                       help="most epochs; the best on the inner validation split is kept")
    train.add_argument("--out", type=output_folder, required=True, help="folder for models, confusion.png, report.json")
    train.add_argument("--seed", type=non_negative_int, default=DEFAULTS.seed)
    train.add_argument("--json", type=output_file, help="also write the report here")
    train.add_argument("--final", action="store_true", help="also train on all recordings -> OUT/model.srm")
    train.add_argument("--stride", type=positive_int, default=DEFAULTS.stride, help="training window stride (steps)")
    train.add_argument("--batch-size", type=positive_int, default=DEFAULTS.batch_size)
    train.add_argument("--lr", type=positive_float, default=DEFAULTS.learning_rate)
    train.add_argument("--heads", type=positive_int, default=Architecture().heads)
    train.add_argument("--no-class-weights", action="store_true")
    train.add_argument("--threads", type=positive_int, default=DEFAULTS.threads, help="torch threads (fixed for determinism)")
    train.add_argument("--validation-fraction", type=fraction_below_one, default=DEFAULTS.validation_fraction,
                       help="share of training users (or recordings) that chooses the epoch; 0: keep the last")
    train.add_argument("--jobs", type=positive_int, default=1, help="folds trained in parallel processes")
    train.add_argument("--cluster", help=CLUSTER_HELP)
    _post_arguments(train, "ema,grammar")
    train.set_defaults(func=run_train)

    evaluate = subparsers.add_parser("evaluate", help="score a trained surgeme model on a dataset")
    evaluate.add_argument("--model", type=model_file, required=True)
    evaluate.add_argument("--dataset", required=True, help="jigsaws:TASK_FOLDER or stitches:FOLDER")
    evaluate.add_argument("--strategy", type=int, choices=(1, 2), help="default: the model's")
    evaluate.add_argument("--out", type=output_folder, help="folder for confusion.png")
    evaluate.add_argument("--json", type=output_file)
    _post_arguments(evaluate, "ema")
    evaluate.set_defaults(func=run_evaluate)


def _post_arguments(parser: argparse.ArgumentParser, default: str) -> None:
    parser.add_argument("--post", default=default,
                        help=f"post-processing filters to score, comma-separated from {', '.join(POST_KINDS)} "
                             f"(default {default}; ema: the paper's EMA + threshold)")
    parser.add_argument("--ema-window", type=positive_int, default=10)
    parser.add_argument("--threshold", type=unit_interval, default=0.8, help="in [0, 1], for every filter")


def run_train(args: argparse.Namespace) -> int:
    from harness.training.session import run_train as train

    return train(args)


def run_evaluate(args: argparse.Namespace) -> int:
    from harness.training.session import run_evaluate as evaluate

    return evaluate(args)
