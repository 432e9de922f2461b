"""`ciac-harness emulate`: the emulated dVRK as services on 127.0.0.1 for a manual dry run.

Both sigma.7 masters stream a simulated hand at 1 kHz, and both PSMs servo in pybullet
at 1 kHz of wall time behind a socketcand server, on the ports that the bundled bench
file `harness/benches/emulated.yaml` names (or on free ports with `--free-ports`). The
command prints the ports and the bench file to hand to `ciac-harness controller`, a
status line every few seconds, and the pacing figures when it stops (Ctrl-C, SIGTERM
or `--duration`). `--live` streams the arms to Foxglove; `--hand foxglove` has a person
drive both masters from Foxglove's Teleop panel (docs/foxglove/). See docs/dry-run.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from harness.cli_defaults import DEFAULT_PORT, EMULATED_BENCH, FOXGLOVE_HAND, MAX_DURATION
from harness.exit_status import BadInput

if TYPE_CHECKING:
    from harness.emulate import EmulatePorts
    from harness.live import LiveView

#: the hands of harness.emulate.HANDS, named here so that the parser does not import pybullet
HANDS = ("still", "wander")
MAX_SEED = 2**31 - 1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("emulate", help="serve the emulated PSMs and masters at wall-clock rate on 127.0.0.1")
    parser.add_argument("--duration", type=float, default=None, help="seconds to serve (default: until Ctrl-C)")
    parser.add_argument("--ports-file", type=Path, default=None,
                        help="write the bench file (YAML) for the ports actually bound, once every service listens")
    parser.add_argument("--free-ports", action="store_true",
                        help=f"bind free ports instead of those {EMULATED_BENCH.name} names")
    parser.add_argument("--hand", choices=sorted([*HANDS, FOXGLOVE_HAND]), default="wander",
                        help="what both masters stream: a seeded minimum-jerk wander, a still hand, or a person's "
                             "hand from Foxglove's Teleop panel (needs --live; docs/foxglove/)")
    parser.add_argument("--live", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"stream the arms to Foxglove on ws://127.0.0.1:PORT (default {DEFAULT_PORT}; 0: any free port)")
    parser.add_argument("--seed", type=int, default=1, help=f"seeds the wander (0 to {MAX_SEED})")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from controller.bench import load_bench
    from harness.dry_run import check_seconds
    from harness.emulate import EmulatePorts
    from harness.live import live_view

    check_seconds("--duration", args.duration, MAX_DURATION)
    if not 0 <= args.seed <= MAX_SEED:
        raise BadInput(f"--seed: expected an integer from 0 to {MAX_SEED}, got {args.seed}")
    if args.hand == FOXGLOVE_HAND and args.live is None:
        raise BadInput("--hand foxglove: the hand follows a Foxglove client, give --live [PORT] too")
    ports = EmulatePorts() if args.free_ports else EmulatePorts.of(load_bench(EMULATED_BENCH))
    with live_view(args.live, budget=None) as live:
        return _serve(args, ports, live)


def _serve(args: argparse.Namespace, ports: EmulatePorts, live: LiveView | None) -> int:
    from controller.bench import dump_bench
    from harness.atomic import write_atomic
    from harness.emulate import EmulatedDvrk, Pacer, interrupt_on_sigterm

    dvrk = EmulatedDvrk(ports, hand=args.hand, seed=args.seed, note=lambda text: print(text, flush=True), live=live)
    try:
        bench = dvrk.start()
    except OSError as error:
        print(f"ciac-harness emulate: cannot listen on {ports}: {error}; is another `ciac-harness emulate` "
              "running? --free-ports picks free ones")
        return 2
    print("emulated dVRK on 127.0.0.1 at wall-clock rate (Ctrl-C to stop):")
    for side, master in bench.masters.items():
        print(f"  sigma.7 {side:5s}  {master.host}:{master.port}  ({args.hand} hand, seed {args.seed})")
    for name, psm in bench.psms.items():
        print(f"  {name} bus    {psm.bus.describe()}")
    text = dump_bench(bench, "written by `ciac-harness emulate` for the ports it bound")
    if args.ports_file is not None:
        write_atomic(args.ports_file, text.encode())
    bench_file = args.ports_file or (None if args.free_ports else EMULATED_BENCH)
    if bench_file is None:
        print(f"bench file (save it, or give --ports-file):\n{text}")
        bench_file = "FILE"
    print(f"bench file: {bench_file}\nin another terminal:  ciac-harness controller --bench {bench_file}", flush=True)
    pacer = Pacer(dvrk.clock)
    try:
        with interrupt_on_sigterm():
            pacer.run(dvrk.step, duration=args.duration)
    except KeyboardInterrupt:
        print("interrupted")
    finally:
        dvrk.close()
    figures = pacer.figures()
    print(f"served {figures['ticks']} physics ticks, {figures['overruns']} overruns (lateness median "
          f"{figures['late_median_us']:.0f} us, p99 {figures['late_p99_us']:.0f} us, max {figures['late_max_us']:.0f} us)"
          f"{dvrk.refusals()}")
    return 0
