"""`ciac-harness controller --bench FILE`: the production controller at 1 kHz on the monotonic clock.

It builds the controller from a bench file exactly as the lab does (`controller.bench.
build_controller`), runs `update(now, period)` every millisecond of a deadline loop
(`harness.emulate.Pacer`, which counts overruns), prints the supervisors' transitions
as they happen and a status line every second, and at the end the link statistics
(frames accepted and rejected by reason, the oldest master state and PSM heartbeat
seen), the controller's events and the `update()` median and p99. The arms are sent
DISABLE on the way out, so they stop cleanly instead of by their watchdog.

Exit status: 0 when no arm ended in FAULT, 1 when one did, 2 when the bench file is
invalid or a device could not be opened, 3 when a link raised out of `update()` (a
client should count such errors, not raise them; the report says which). SIGTERM
ends the run like Ctrl-C.
"""
from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from collections.abc import Callable
from contextlib import ExitStack, suppress
from pathlib import Path
from time import perf_counter

import can
import numpy as np

from controller.bench import BenchError, DeviceOpenError, build_controller, load_bench
from controller.controller import Controller
from firmware_io.clock import Clock, MonotonicClock
from firmware_io.psm_bus import PsmNotReady
from harness.atomic import write_atomic
from harness.emulate import PERIOD, Pacer, interrupt_on_sigterm

BENCH_DIR = Path(__file__).resolve().parent.parent / "benches"
STATUS_EVERY = 1.0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("controller", help="run the production controller against the devices of a bench file")
    parser.add_argument("--bench", required=True, help="bench file (YAML), or a bundled one by name: emulated")
    parser.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    parser.set_defaults(func=main)


def bench_path(name: str) -> Path:
    """An existing file, or a bench bundled in harness/benches/ by its name."""
    candidate = Path(name)
    if candidate.exists():
        return candidate
    bundled = BENCH_DIR / f"{name}.yaml"
    if not bundled.exists():
        known = sorted(p.stem for p in BENCH_DIR.glob("*.yaml"))
        raise FileNotFoundError(f"no bench file {name!r}: bundled ones are {known}, or give a path")
    return bundled


def _ms(seconds: float) -> float | None:
    return round(seconds * 1e3, 3) if math.isfinite(seconds) else None


class DryRun:
    """One controller driven tick by tick, with what its report needs gathered outside `update`."""

    def __init__(self, controller: Controller, clock: Clock, period: float = PERIOD,
                 say: Callable[[str], None] = print) -> None:
        self.controller, self.clock, self.period, self.say = controller, clock, period, say
        self.update_s: list[float] = []
        arms = controller.links
        self._seen_safety = dict.fromkeys(arms, 0)
        self._seen_events = 0
        self.event_counts: Counter[str] = Counter()
        self.max_master_age = dict.fromkeys(arms, 0.0)
        self.max_heartbeat_age = dict.fromkeys(arms, 0.0)
        self.fresh_state_ticks = dict.fromkeys(arms, 0)
        self._last_state_time = dict.fromkeys(arms, None)
        self._next_status = STATUS_EVERY

    def tick(self, now: float) -> None:
        start = perf_counter()
        self.controller.update(now, self.period)
        self.update_s.append(perf_counter() - start)
        self._watch(now)

    def _watch(self, now: float) -> None:
        for arm, link in self.controller.links.items():
            events = link.supervisor.events
            for event in events[self._seen_safety[arm]:]:
                self.say(f"{event.time:9.3f} s  PSM{arm} -> {event.state.value}: {event.reason}")
            self._seen_safety[arm] = len(events)
            if link.master.latest is not None:
                self.max_master_age[arm] = max(self.max_master_age[arm], link.master.age())
            if link.psm.robot_state is not None:
                self.max_heartbeat_age[arm] = max(self.max_heartbeat_age[arm], link.psm.heartbeat_age())
            try:
                stamp = link.psm.measured_js().timestamp
            except PsmNotReady:
                continue
            if stamp != self._last_state_time[arm]:
                self.fresh_state_ticks[arm] += 1
                self._last_state_time[arm] = stamp
        for event in self.controller.events[self._seen_events:]:
            key = f"PSM{event.arm} {event.kind}"
            if not self.event_counts[key]:
                self.say(f"{event.time:9.3f} s  PSM{event.arm} {event.kind}: {event.detail} (further ones counted)")
            self.event_counts[key] += 1
        self._seen_events = len(self.controller.events)
        if now >= self._next_status:
            self._next_status += STATUS_EVERY
            self.say(f"{now:9.3f} s  " + "  ".join(
                f"PSM{arm} {link.supervisor.state.value} (master {_ms(link.master.age())} ms, "
                f"heartbeat {_ms(link.psm.heartbeat_age())} ms)" for arm, link in self.controller.links.items()))

    def figures(self) -> dict:
        arms = {}
        for arm, link in self.controller.links.items():
            master, psm = link.master, link.psm
            arms[f"psm{arm}"] = {
                "supervisor": link.supervisor.state.value,
                "master": {"connected": master.connected, "accepted": master.decoder.accepted,
                           "missed": master.decoder.missed, "rejected": dict(master.decoder.rejected),
                           "age_ms": _ms(master.age()), "max_age_ms": _ms(self.max_master_age[arm])},
                "psm": {"robot_state": psm.robot_state, "fault": psm.fault_code,
                        "ticks_with_fresh_state": self.fresh_state_ticks[arm], "rejected": dict(psm.rejected),
                        "bus_errors": psm.bus_errors, "send_errors": psm.send_errors,
                        "heartbeat_age_ms": _ms(psm.heartbeat_age()),
                        "max_heartbeat_age_ms": _ms(self.max_heartbeat_age[arm])},
            }
        times = np.array(self.update_s or [0.0]) * 1e6
        return {
            "arms": arms,
            "safety_events": [{"time": e.time, "arm": e.arm, "state": e.state.value, "reason": e.reason}
                              for e in self.controller.safety_events()],
            "controller_events": dict(self.event_counts + Counter(  # repeats are counted, not stored
                {f"PSM{arm} {kind}": n for (arm, kind), n in self.controller.repeats.items()})),
            "update_median_us": float(np.median(times)), "update_p99_us": float(np.percentile(times, 99)),
            "update_max_us": float(times.max()),
        }


def _report(figures: dict) -> str:
    lines = [f"{'':6s} {'supervisor':10s} {'master accepted/missed':>22s} {'max age ms':>10s} "
             f"{'PSM state':>9s} {'fresh ticks':>11s} {'max heartbeat ms':>16s}  rejected"]
    for name, arm in figures["arms"].items():
        m, p = arm["master"], arm["psm"]
        rejected = {f"master {k}": v for k, v in m["rejected"].items()} | {f"bus {k}": v for k, v in p["rejected"].items()}
        lines.append(f"{name:6s} {arm['supervisor']:10s} {m['accepted']:>13d}/{m['missed']:<8d} "
                     f"{m['max_age_ms']!s:>10s} {p['robot_state']!s:>9s} {p['ticks_with_fresh_state']:>11d} "
                     f"{p['max_heartbeat_age_ms']!s:>16s}  {rejected or '-'}")
    lines.append(f"update() median {figures['update_median_us']:.1f} us, p99 {figures['update_p99_us']:.1f} us, "
                 f"max {figures['update_max_us']:.1f} us; {figures['ticks']} ticks, {figures['overruns']} overruns "
                 f"(lateness p99 {figures['late_p99_us']:.0f} us, max {figures['late_max_us']:.0f} us)")
    if figures["controller_events"]:
        lines.append(f"controller events: {figures['controller_events']}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    try:
        path = bench_path(args.bench)
        bench = load_bench(path)
    except (FileNotFoundError, BenchError) as error:
        print(f"ciac-harness controller: {error}")
        return 2
    clock = MonotonicClock()
    with ExitStack() as resources:
        try:
            controller = build_controller(bench, clock, resources)
        except DeviceOpenError as error:
            print(f"ciac-harness controller: could not open {error}")
            return 2
        print(f"controller on bench {bench.name!r} ({path}): " + ", ".join(
            f"PSM{arm} <- {master.describe()}, bus {psm.describe()}" for arm, master, psm in bench.arms()), flush=True)
        run, pacer = DryRun(controller, clock, PERIOD), Pacer(clock, PERIOD)
        stopped_by = None
        try:
            with interrupt_on_sigterm():
                pacer.run(run.tick, duration=args.duration)
        except KeyboardInterrupt:
            print("interrupted")
        except (can.CanError, OSError) as error:  # a client let a dead link raise (see the report)
            stopped_by = f"{type(error).__name__}: {error}".split("  Traceback")[0].strip()
            print(f"the control loop stopped: {stopped_by}")
        for link in controller.links.values():
            with suppress(can.CanError, OSError):
                link.psm.disable()
        figures = {"bench": str(path), "duration_s": round(clock.now(), 3), "stopped_by": stopped_by,
                   **pacer.figures(), **run.figures()}
    print(_report(figures))
    if args.json:
        write_atomic(args.json, json.dumps(figures, indent=2).encode())
    if stopped_by is not None:
        return 3
    faulted = any(arm["supervisor"] == "FAULT" for arm in figures["arms"].values())
    return 1 if faulted else 0
