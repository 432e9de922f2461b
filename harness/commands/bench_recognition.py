"""`ciac-harness bench-recognition`: surgeme inference per step and training throughput
(`harness.benchmarks.recognition`), printed as a table."""
from __future__ import annotations

import argparse

from harness.cli_types import model_file, non_negative_int, output_file, positive_int
from harness.training.config import TrainConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench-recognition", help="surgeme inference per step and training throughput")
    parser.add_argument("--model", type=model_file, help="a model file (default: an untrained default model)")
    parser.add_argument("--steps", type=positive_int, default=2000, help="timed online steps")
    parser.add_argument("--train-recordings", type=positive_int, default=8, help="synthetic recordings of 600 steps")
    parser.add_argument("--threads", type=positive_int, default=TrainConfig().threads, help="torch threads for training")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--json", type=output_file)
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import json

    from rich.console import Console
    from rich.table import Table

    from harness.atomic import write_atomic
    from harness.benchmarks.recognition import recognition_figures
    from harness.cli_types import load_model_flag

    model = load_model_flag(args.model) if args.model else None
    result = recognition_figures(model, args.steps, args.train_recordings, args.threads, args.seed)
    online_stats = result["online_step"]
    table = Table(title="surgeme recognition")
    for column in ("what", "median", "p99", "n"):
        table.add_column(column, justify="left" if column == "what" else "right")
    table.add_row("online step (push: inference + EMA)", f"{online_stats['median_ms']:.3f} ms",
                  f"{online_stats['p99_ms']:.3f} ms", str(online_stats["samples"]))
    for what, key in (("eager forward, batch 1", "eager_forward_batch1"), ("grammar filter update", "grammar_filter_update")):
        stats = result[key]
        table.add_row(what, f"{stats['median_ms']:.3f} ms", f"{stats['p99_ms']:.3f} ms", str(stats["samples"]))
    console = Console()
    console.print(table)
    training = result["training"]
    console.print(f"eager / online median: {result['eager_over_online']:.2f}x; training: "
                  f"{training['windows_per_s']:.0f} windows/s ({training['windows']} windows, "
                  f"{args.threads} threads, batch {training['batch_size']})")
    if args.json is not None:
        write_atomic(args.json, (json.dumps(result, indent=2) + "\n").encode())
    return 0
