"""`ciac-harness emulate`: the emulated dVRK as services on 127.0.0.1 for a manual dry run.

Both sigma.7 masters stream a simulated hand at 1 kHz, and both PSMs servo in pybullet
at 1 kHz of wall time behind a socketcand server, on the ports that the bundled bench
file `harness/benches/emulated.yaml` names (or on free ports with `--free-ports`). The
command prints the ports and the bench file to hand to `ciac-harness controller`, a
status line every few seconds, and the pacing figures when it stops (Ctrl-C, SIGTERM
or `--duration`). `--live` streams the arms to Foxglove; `--hand foxglove` has a person
drive both masters from Foxglove's Teleop panel (docs/foxglove/). `--scenario
four-throw-suture` serves the paper's bench instead: the suture world, its simulated
operator on both masters and the endoscope as MJPEG (`harness.emulate_suture`), a
bench file with the camera, task, C-IAC and recognition sections and the operator's
ground-truth surgeme timeline; it ends when the operator has finished. See docs/dry-run.md.
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from typing import TYPE_CHECKING

from harness.cli_defaults import DEFAULT_PORT, EMULATED_BENCH, FOXGLOVE_HAND, MAX_DURATION, timeline_beside
from harness.cli_types import model_file, output_file
from harness.exit_status import BadInput

if TYPE_CHECKING:
    from harness.emulate import EmulatePorts
    from harness.live import LiveView

#: the hands of harness.emulate.HANDS, named here so that the parser does not import pybullet
HANDS = ("still", "wander")
MAX_SEED = 2**31 - 1
SKILLS = ("novice", "intermediate", "expert")
#: the endoscope's MJPEG port beside those of the bundled bench (which names no camera)
CAMERA_PORT = 47310
#: the recogniser the paper's bench runs by default
BUNDLED_MODEL = Path(__file__).resolve().parents[1] / "models" / "suture-expert.srm"
#: flags that only mean something with --scenario
SCENARIO_FLAGS = ("skill", "controller", "model", "timeline")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("emulate", help="serve the emulated PSMs and masters at wall-clock rate on 127.0.0.1")
    parser.add_argument("--duration", type=float, default=None, help="seconds to serve (default: until Ctrl-C)")
    parser.add_argument("--ports-file", type=Path, default=None,
                        help="write the bench file (YAML) for the ports actually bound, once every service listens")
    parser.add_argument("--free-ports", action="store_true",
                        help=f"bind free ports instead of those {EMULATED_BENCH.name} names")
    parser.add_argument("--hand", choices=sorted([*HANDS, FOXGLOVE_HAND]), default=None,
                        help="what both masters stream: a seeded minimum-jerk wander (default), a still hand, or a "
                             "person's hand from Foxglove's Teleop panel (needs --live; docs/foxglove/)")
    parser.add_argument("--scenario", default=None, metavar="NAME",
                        help="serve a suture scenario (four-throw-suture, or a YAML path): its world, its simulated "
                             "operator on both masters, its endoscope as MJPEG on 127.0.0.1")
    parser.add_argument("--skill", choices=SKILLS, default=None, help="the operator's level with --scenario (default expert)")
    parser.add_argument("--controller", choices=("ciac", "traditional"), default=None,
                        help="with --scenario: the bench file gets a ciac section and the operator uses the "
                             "orientation pedal (ciac, default), or neither (traditional)")
    parser.add_argument("--model", type=model_file, default=None,
                        help=f"with --scenario: the recogniser model file the bench names (default {BUNDLED_MODEL})")
    parser.add_argument("--timeline", type=output_file, default=None, metavar="FILE",
                        help="with --scenario: the operator's ground-truth surgemes (JSON), kept up to date "
                             "(default: beside --ports-file, as NAME.timeline.json)")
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
    if args.scenario is not None and args.hand is not None:
        raise BadInput(f"--hand {args.hand}: with --scenario the scenario's operator drives both masters")
    if args.scenario is None:
        given = [f"--{name}" for name in SCENARIO_FLAGS if getattr(args, name) is not None]
        if given:
            raise BadInput(f"{', '.join(given)}: only with --scenario (a suture scenario such as four-throw-suture)")
    if args.hand == FOXGLOVE_HAND and args.live is None:
        raise BadInput("--hand foxglove: the hand follows a Foxglove client, give --live [PORT] too")
    ports = EmulatePorts() if args.free_ports else EmulatePorts.of(load_bench(EMULATED_BENCH))
    if args.scenario is not None:
        ports = ports if args.free_ports else dataclasses.replace(ports, camera=CAMERA_PORT)
        with live_view(args.live, budget=None) as live:
            return _serve_suture(args, ports, live)
    args.hand = args.hand or "wander"
    with live_view(args.live, budget=None) as live:
        return _serve(args, ports, live)


def _serve(args: argparse.Namespace, ports: EmulatePorts, live: LiveView | None) -> int:
    from controller.bench import dump_bench
    from harness.atomic import write_atomic
    from harness.emulate import EmulatedDvrk, Pacer, interrupt_on_sigterm, quiet_gc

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
        with interrupt_on_sigterm(), quiet_gc() as collect:
            pacer.run(dvrk.step, duration=args.duration, housekeeping=collect)
    except KeyboardInterrupt:
        print("interrupted")
    finally:
        dvrk.close()
    figures = pacer.figures()
    print(f"served {figures['ticks']} physics ticks, {figures['overruns']} overruns (lateness median "
          f"{figures['late_median_us']:.0f} us, p99 {figures['late_p99_us']:.0f} us, max {figures['late_max_us']:.0f} us)"
          f"{dvrk.refusals()}")
    return 0


def _serve_suture(args: argparse.Namespace, ports: EmulatePorts, live: LiveView | None) -> int:
    """`--scenario`: the suture world served until the operator finishes (or --duration, Ctrl-C)."""
    from controller.recognition.model import ModelFileError, read_header  # torch: only for the suture
    from harness.atomic import write_atomic
    from harness.emulate import Pacer, interrupt_on_sigterm, quiet_gc
    from harness.emulate_bench import suture_bench_text
    from harness.emulate_suture import TimelineFile, WallClockSuture
    from harness.scenarios import load_scenario
    from harness.suture.task import SutureTask

    scenario = load_scenario(args.scenario, SutureTask)
    if not scenario.endoscope.enabled:
        raise BadInput(f"--scenario {args.scenario}: endoscope.enabled is false; emulate serves the suture's endoscope")
    model = (args.model or BUNDLED_MODEL).resolve()
    try:
        header, _ = read_header(model)
    except ModelFileError as error:
        raise BadInput(f"--model: {error}") from None
    skill, controller = args.skill or "expert", args.controller or "ciac"
    timeline_file = args.timeline or (timeline_beside(args.ports_file)
                                      if args.ports_file is not None else None)
    suture = WallClockSuture(scenario, skill, seed=args.seed, ports=ports, assisted=controller == "ciac",
                             note=lambda text: print(text, flush=True), live=live)
    try:
        bench = suture.start()
    except OSError as error:
        print(f"ciac-harness emulate: cannot listen on {ports}: {error}; is another `ciac-harness emulate` "
              "running? --free-ports picks free ones")
        return 2
    print(f"emulated dVRK with the {scenario.name} world on 127.0.0.1 at wall-clock rate (Ctrl-C to stop):")
    for side, master in bench.masters.items():
        print(f"  sigma.7 {side:5s}  {master.host}:{master.port}  ({skill} suture operator, seed {args.seed})")
    for name, psm in bench.psms.items():
        print(f"  {name} bus    {psm.bus.describe()}")
    print(f"  endoscope    {suture.camera.url}  ({scenario.endoscope.camera.rate_hz:g} Hz MJPEG)")
    text = suture_bench_text(bench, scenario, suture.world, suture.camera_model, suture.camera.url, model,
                             float(header["rate_hz"]), controller == "ciac",
                             f"written by `ciac-harness emulate --scenario {args.scenario}` for the ports it bound")
    timeline = TimelineFile(suture, timeline_file) if timeline_file is not None else None
    pacer = Pacer(suture.clock)
    try:
        if timeline is not None:
            timeline.start()
        if args.ports_file is not None:
            write_atomic(args.ports_file, text.encode())
            print(f"bench file: {args.ports_file}")
        else:
            print(f"bench file (save it, or give --ports-file):\n{text}")
        if timeline is not None:
            print(f"ground-truth surgeme timeline: {timeline_file}")
        print(f"in another terminal:  ciac-harness controller --bench {args.ports_file or 'FILE'}", flush=True)
        with interrupt_on_sigterm(), quiet_gc() as collect:
            pacer.run(suture.step, duration=args.duration, stop=suture.done, housekeeping=collect)
    except KeyboardInterrupt:
        print("interrupted")
    finally:
        suture.close()
        if timeline is not None:
            timeline.close()
    figures, camera = pacer.figures(), suture.camera.figures()
    operator = suture.operator
    outcome = (f"the operator finished {operator.throw} throws" if operator.done else
               f"the operator was at throw {operator.throw} ({operator.surgeme.label})" if suture.started
               else "the operator never started (no controller enabled both arms)")
    print(f"{outcome}; served {figures['ticks']} physics ticks, {figures['overruns']} overruns (lateness median "
          f"{figures['late_median_us']:.0f} us, p99 {figures['late_p99_us']:.0f} us, max {figures['late_max_us']:.0f} us)"
          f"{suture.dvrk.refusals()}")
    print(f"endoscope (its own process): {camera['offered']} frames offered, {camera['published']} published "
          f"({_figure(camera['rate_hz'], 'Hz')}), {camera['superseded']} superseded, {camera['lost']} lost to feed "
          f"faults{'; the camera process died' if camera['link_lost'] else ''}; render median "
          f"{_figure(camera['render_median_ms'], 'ms')} (p99 {_figure(camera['render_p99_ms'], 'ms')}), "
          f"encode median {_figure(camera['encode_median_ms'], 'ms')} (p99 {_figure(camera['encode_p99_ms'], 'ms')})")
    return 0


def _figure(value: float | None, unit: str) -> str:
    return "n/a" if value is None else f"{value:.1f} {unit}"
