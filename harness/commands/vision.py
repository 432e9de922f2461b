"""`ciac-harness vision-accuracy | vision-occlusion | vision-bench`: the vision experiments of
`harness.vision_experiments` (the paper's Table I, detection against occlusion, frame costs),
printed and written as JSON."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from harness.cli_types import int_at_least, non_negative_int, output_file, positive_int, unit_interval


def _print_table(fig: dict) -> None:
    from harness.vision_experiments import AXES

    print(f"CHENA pose error at {fig['poses']} random PSM1 poses (seed {fig['seed']}): mean (std) of |error|")
    print(f"{'':34s}" + "".join(f"{a:>16s}" for a in AXES))
    for name, label in (("paper", "paper, vision (Table I)"), ("vision", "vision"), ("kinematics", "kinematics, cable stretch"),
                        ("vision_encoder_registration", "vision, registered on encoders")):
        row = fig[name]
        print(f"{label:34s}" + "".join(f"{row['mean'][a]:8.3f} ({row['std'][a]:5.3f})" for a in AXES))
    for name, reg in fig["registration"].items():
        print(f"registration on {name} ({fig['calibration_poses']} poses): residual rms {reg['residual_rms_mm']:.3f} mm "
              f"{reg['residual_rms_deg']:.3f} deg, median {reg['residual_median_mm']:.3f} mm {reg['residual_median_deg']:.3f} deg; "
              f"T_camera_psm1 off by {reg['error_mm']:.3f} mm {reg['error_deg']:.3f} deg")
    print(f"keydot missed in {fig['keydot_missed_in_view']} frames where it was wholly in view")
    print("acceptance: " + ", ".join(f"{k}={v}" for k, v in fig["acceptance"].items()))


def _write(path: Path | None, figures: dict) -> None:
    import json

    from harness.atomic import write_atomic

    if path is not None:
        write_atomic(path, (json.dumps(figures, indent=2) + "\n").encode())
        print(f"wrote {path}")


def _run_accuracy(args: argparse.Namespace) -> int:
    from harness.vision_experiments import accuracy

    figures = accuracy(args.poses, args.seed, args.calibration_poses)
    _print_table(figures)
    _write(args.json, figures)
    return 0


def _run_occlusion(args: argparse.Namespace) -> int:
    from harness.vision_experiments import occlusion

    figures = occlusion(args.frames, args.seed, args.fractions)
    print(f"detection at {figures['frames_per_level']} random PSM1 poses per level (seed {figures['seed']}); "
          "hidden = fraction not showing, as the renderer measured it")
    print(f"{'covered':>8s} {'board hidden':>13s} {'board det.':>11s} {'keydot hidden':>14s} {'keydot det.':>12s}"
          f"  {'det. when unoccluded (board, keydot)':>38s}  det. when wholly hidden")
    for lv in figures["levels"]:
        unocc = ", ".join("-" if r is None else f"{r:.3f} of {n}" for r, n in zip(lv["detected_when_unoccluded"], lv["unoccluded_frames"]))
        print(f"{lv['covered']:8.2f} {lv['board_hidden_mean']:13.3f} {lv['board_detected']:11.3f} "
              f"{lv['keydot_hidden_mean']:14.3f} {lv['keydot_detected']:12.3f}  {unocc:>38s}  {lv['detected_when_wholly_hidden']}")
    _write(args.json, figures)
    return 0


def _run_frame_costs(args: argparse.Namespace) -> int:
    from harness.vision_experiments import frame_costs

    figures = frame_costs(args.frames, args.seed)
    for key, value in figures.items():
        print(f"{key:36s} {value:.3f}" if isinstance(value, float) else f"{key:36s} {value}")
    _write(args.json, figures)
    return 0


def _common(parser: argparse.ArgumentParser, func: Callable[[argparse.Namespace], int]) -> None:
    parser.add_argument("--seed", type=non_negative_int, default=1)
    parser.add_argument("--json", type=output_file, default=None)
    parser.set_defaults(func=func)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("vision-accuracy", help="the paper's Table I: CHENA pose error, vision vs kinematics")
    p.add_argument("--poses", type=positive_int, default=80)
    p.add_argument("--calibration-poses", type=int_at_least(3), default=30, help="at least 3: a registration needs them")
    _common(p, _run_accuracy)
    p = subparsers.add_parser("vision-occlusion", help="board and keydot detection rate against the covered fraction")
    p.add_argument("--frames", type=positive_int, default=200, help="frames per covered fraction")
    p.add_argument("--fractions", type=unit_interval, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    _common(p, _run_occlusion)
    p = subparsers.add_parser("vision-bench", help="median frame synthesis and detection time at 640x480")
    p.add_argument("--frames", type=positive_int, default=300)
    _common(p, _run_frame_costs)
