"""The dry run of `ciac-harness controller --bench FILE`: the production controller at 1 kHz on the monotonic clock.

It builds the whole system a bench file describes exactly as the lab does
(`controller.system.build_system`: teleoperation, and the endoscope, recogniser and
C-IAC of its optional sections, their slow steps in WALL_CLOCK worker threads), runs
`update(now, period)` every millisecond of a deadline loop (`harness.emulate.Pacer`,
which counts overruns), prints the supervisors' transitions as they happen and a status
line every second, and at the end the link statistics (frames accepted and rejected by
reason, the oldest master state and PSM heartbeat seen), the controller's events, the
suture's figures (`harness.dry_run_task`: throws, surgeme and throw times, lambda, the
online accuracy against emulate's timeline) and the timing figures of issue 12. The
arms are sent DISABLE on the way out, so they stop cleanly instead of by their watchdog.

With a throw sequence (C-IAC's, or one the dry run runs on the recogniser's output for a
traditional bench with recognition and task sections), the run ends when it reports the
suture done. The loop runs with the garbage collector frozen after setup and disabled
while it runs, collecting once a second after a tick (`quiet_gc`, the Pacer's housekeeping), and with
`--realtime P` the loop's thread runs at SCHED_FIFO P, the workers at P - 1 (`Realtime`).

A dry run that can no longer reach its devices stops rather than sitting in FAULT:
when a master has sent no frame within `--master-deadline` s of the start, or every
link of an arm (its master and its PSM's heartbeat) has been silent for `LOST_AFTER`
s, the report names the lost devices. python-can's log (a failed recv comes with its
traceback) is printed as one line each on stderr.

Exit status (harness.exit_status): 0 when no arm ended in FAULT (and, with a throw
sequence, the suture is done), 1 when one did or the suture was not done when the run
ended (--duration, Ctrl-C), 2 for a bad flag, an invalid bench file or a device that
could not be opened, 3 when a device was lost (or a link raised out of `update()`).
SIGTERM ends the run like Ctrl-C.
`--live` streams what the controller sees to Foxglove (`harness.controller_view`).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import threading
import time
from array import array
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack, suppress
from pathlib import Path
from time import perf_counter

import can
import cv2
import numpy as np

from controller.bench import PAIRS, BenchConfig, BenchError, load_bench
from controller.device_registry import DeviceOpenError
from controller.controller import Controller
from controller.system import build_system
from firmware_io.clock import Clock, MonotonicClock
from firmware_io.psm_bus import PsmNotReady
from harness.atomic import write_atomic
from harness.controller_view import ControllerView
from harness.cli_defaults import BENCH_DIR, MASTER_DEADLINE, MAX_DURATION, MAX_MASTER_DEADLINE, timeline_beside
from harness.dry_run_task import TaskWatch, load_timeline
from harness.emulate import PERIOD, Pacer, interrupt_on_sigterm, quiet_gc
from harness.exit_status import BadInput, ExitStatus
from harness.live import LiveView, live_view

STATUS_EVERY = 1.0
#: s of silence on every link of an arm after which its devices count as lost
LOST_AFTER = 1.0


def check_seconds(flag: str, value: float | None, most: float) -> None:
    """BadInput unless `value` (None: not given) is a finite number of seconds in (0, most]."""
    if value is not None and not (math.isfinite(value) and 0 < value <= most):
        raise BadInput(f"{flag}: expected seconds in (0, {most:g}], got {value!r}")


class _FirstLine(logging.Formatter):
    """A python-can record as one line: its message up to any traceback text it carries."""

    def format(self, record: logging.LogRecord) -> str:
        lines = record.getMessage().split("Traceback")[0].strip().splitlines() or [""]
        return f"python-can {record.levelname.lower()}: {lines[0].strip()}"


@contextlib.contextmanager
def can_log_on_one_line() -> Iterator[None]:
    """Within the block, python-can logs one line a record on stderr, never to stdout and
    never with a traceback (its socketcand client logs a failed recv with one)."""
    log = logging.getLogger("can")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_FirstLine())
    before = log.handlers[:], log.propagate
    log.handlers[:], log.propagate = [handler], False
    try:
        yield
    finally:
        log.handlers[:], log.propagate = before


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


def _who(arm: int) -> str:
    """Who an event is about: arm 0 is the whole controller (its loop overruns, the camera)."""
    return f"PSM{arm}" if arm else "controller"


def device_names(arm: int) -> tuple[str, str]:
    """The names the report gives an arm's master and PSM: master_right, psm1."""
    side, psm = PAIRS[arm]
    return f"master_{side}", psm


class DryRun:
    """One controller driven tick by tick, with what its report needs gathered outside `update`.

    It also tells when the devices are gone: `stop` is set, with `stopped_by` and `lost`
    saying why, when a master has sent nothing `master_deadline` s after the first tick,
    or when every link of an arm has been silent for `lost_after` s (a device never heard
    counts as silent since the first tick). `lost` then names every device silent that
    long, and every master whose connection has closed.
    """

    def __init__(self, controller: Controller, clock: Clock, period: float = PERIOD,
                 say: Callable[[str], None] = print, master_deadline: float = MASTER_DEADLINE,
                 lost_after: float = LOST_AFTER, addresses: Mapping[str, str] | None = None,
                 view: ControllerView | None = None, task: TaskWatch | None = None) -> None:
        self.controller, self.clock, self.period, self.say = controller, clock, period, say
        self.view = view  # a live view of what the controller sees
        self.task = task  # the suture followed: the run ends when its throw sequence is done
        self.master_deadline, self.lost_after = master_deadline, lost_after
        self.addresses = dict(addresses or {})
        self.update_s = array("d")  # 8 bytes a tick, no float object kept
        self.stop = threading.Event()
        self.stopped_by: str | None = None
        self.lost: list[str] = []
        self._started: float | None = None
        arms = controller.links
        self._links = list(arms.items())  # iterated every tick: no view or dict built
        self._ages = {arm: [math.inf, math.inf] for arm in arms}  # the master's and the PSM heartbeat's last age
        self._masters_heard = False
        self.quiet_ticks = dict.fromkeys(arms, 0)  # ticks since any link of the arm was last heard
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
        if self.view is not None:
            self.view.after_update(now)
        task = self.task
        if task is not None:
            task.tick(now)
            if task.done and not self.stop.is_set():
                self.say(f"{now:9.3f} s  the throw sequence reports the suture done")
                self.stop.set()
        self._watch(now)
        self._check_links(now)

    def _check_links(self, now: float) -> None:
        """Stop the run once a master never spoke by its deadline or an arm's links are all silent.

        A quiet tick builds nothing (no dict, list or slice): the 1 kHz loop's budget."""
        if self._started is None:
            self._started = now
        running = now - self._started
        lost_after, gone = self.lost_after, False
        for arm, link in self._links:
            master_age, psm_age = link.master.age(), link.psm.heartbeat_age()
            ages = self._ages[arm]
            if master_age < ages[0] or psm_age < ages[1]:  # a fresh frame resets an age
                self.quiet_ticks[arm] = 0
            else:
                self.quiet_ticks[arm] += 1
            ages[0], ages[1] = master_age, psm_age
            gone = gone or (min(master_age, running) >= lost_after and min(psm_age, running) >= lost_after)
        if running >= self.master_deadline and not self._masters_heard:
            mute = [device_names(arm)[0] for arm, link in self._links if link.master.latest is None]
            self._masters_heard = not mute
            if mute:
                self._lose(mute, f"no master frames for {self.master_deadline:g} s from {self._where(mute)}")
                return
        if gone:
            self._lose_silent(running)

    def _lose_silent(self, running: float) -> None:
        """Every link of an arm silent for `lost_after`: name the arms and every device lost."""
        silence = {}
        for arm, link in self._links:
            master, psm = device_names(arm)
            silence[master], silence[psm] = min(link.master.age(), running), min(link.psm.heartbeat_age(), running)
        gone = [arm for arm, _ in self._links if all(silence[name] >= self.lost_after for name in device_names(arm))]
        closed = {device_names(arm)[0] for arm, link in self._links if not link.master.connected}
        lost = [name for name, quiet in silence.items() if quiet >= self.lost_after or name in closed]
        arms = " and ".join(f"PSM{arm}" for arm in gone)
        self._lose(lost, f"every link of {arms} silent for {self.lost_after:g} s; lost {self._where(lost)}")

    def _where(self, names: list[str]) -> str:
        return ", ".join(f"{name} ({self.addresses[name]})" if name in self.addresses else name for name in names)

    def _lose(self, lost: list[str], reason: str) -> None:
        self.lost, self.stopped_by = lost, reason
        self.stop.set()

    def _watch(self, now: float) -> None:
        """Print new transitions and first events, keep the oldest ages seen; nothing is built
        unless a transition or an event came."""
        for arm, link in self._links:
            events = link.supervisor.events
            if len(events) > self._seen_safety[arm]:
                for event in events[self._seen_safety[arm]:]:
                    self.say(f"{event.time:9.3f} s  PSM{arm} -> {event.state.value}: {event.reason}")
                self._seen_safety[arm] = len(events)
            master, psm = link.master, link.psm
            if master.latest is not None:
                age = master.age()
                if age > self.max_master_age[arm]:
                    self.max_master_age[arm] = age
            if psm.robot_state is not None:
                age = psm.heartbeat_age()
                if age > self.max_heartbeat_age[arm]:
                    self.max_heartbeat_age[arm] = age
            try:
                stamp = psm.measured_js().timestamp
            except PsmNotReady:
                continue
            if stamp != self._last_state_time[arm]:
                self.fresh_state_ticks[arm] += 1
                self._last_state_time[arm] = stamp
        events = self.controller.events
        if len(events) > self._seen_events:
            for event in events[self._seen_events:]:
                key = f"{_who(event.arm)} {event.kind}"
                if not self.event_counts[key]:
                    self.say(f"{event.time:9.3f} s  {key}: {event.detail} (further ones counted)")
                self.event_counts[key] += 1
            self._seen_events = len(events)
        if now >= self._next_status:
            self._next_status = max(self._next_status + STATUS_EVERY, now)  # no burst after a stall
            task = "" if self.task is None else "  " + self.task.status()
            self.say(f"{now:9.3f} s  " + "  ".join(
                f"PSM{arm} {link.supervisor.state.value} (master {_ms(link.master.age())} ms, "
                f"heartbeat {_ms(link.psm.heartbeat_age())} ms)" for arm, link in self.controller.links.items())
                + task)

    def figures(self) -> dict:
        arms = {}
        for arm, link in self.controller.links.items():
            master, psm = link.master, link.psm
            master_name, psm_name = device_names(arm)
            arms[psm_name] = {
                "supervisor": link.supervisor.state.value,
                "quiet_ticks": self.quiet_ticks[arm],
                "master": {"lost": master_name in self.lost,
                           "connected": master.connected, "accepted": master.decoder.accepted,
                           "missed": master.decoder.missed, "rejected": dict(master.decoder.rejected),
                           "age_ms": _ms(master.age()), "max_age_ms": _ms(self.max_master_age[arm])},
                "psm": {"robot_state": "lost" if psm_name in self.lost else psm.robot_state, "fault": psm.fault_code,
                        "ticks_with_fresh_state": self.fresh_state_ticks[arm], "rejected": dict(psm.rejected),
                        "bus_errors": psm.bus_errors, "send_errors": psm.send_errors,
                        "heartbeat_age_ms": _ms(psm.heartbeat_age()),
                        "max_heartbeat_age_ms": _ms(self.max_heartbeat_age[arm])},
            }
        times = (np.frombuffer(self.update_s, dtype=float) if len(self.update_s) else np.zeros(1)) * 1e6
        return {
            "stopped_by": self.stopped_by,
            "lost": self.lost,
            "arms": arms,
            "safety_events": [{"time": e.time, "arm": e.arm, "state": e.state.value, "reason": e.reason}
                              for e in self.controller.safety_events()],
            "controller_events": dict(self.event_counts + Counter(  # repeats are counted, not stored
                {f"{_who(arm)} {kind}": n for (arm, kind), n in self.controller.repeats.items()})),
            "update_median_us": float(np.median(times)), "update_p99_us": float(np.percentile(times, 99)),
            "update_max_us": float(times.max()),
        }


#: s at most spent reading what the devices sent while the system was being built
CATCH_UP_FOR = 5.0
#: a round of polls this quick (s) has nothing left over from the setup
CAUGHT_UP = 2e-4


def catch_up(controller: Controller, clock: Clock, most: float = CATCH_UP_FOR) -> float:
    """Read, before the first tick, what the devices streamed while the system was built.

    The masters stream at 1 kHz and the PSMs report from the moment their links open, but
    the camera, the model and torch take seconds to load after that: a first `update()`
    that decoded those seconds of backlog took over a second (the PSMs' watchdog faulted
    both arms). Polling every link until a round is quick costs the same once, before any
    deadline. Returns the seconds spent."""
    start = clock.now()
    while clock.now() - start < most:
        round_start = perf_counter()
        for link in controller.links.values():
            link.master.poll()
            link.psm.poll()
        if perf_counter() - round_start < CAUGHT_UP:
            break
    return clock.now() - start


def timing_figures(pacer: Pacer, controller: Controller, update_us: dict) -> dict:
    """The real-time keys of issue 12, point 4 (`update_us` from `DryRun.figures`)."""
    vision, recognition = controller.vision, controller.recognition
    return {
        "ticks": pacer.ticks,
        "overrun_fraction": pacer.overruns / pacer.ticks if pacer.ticks else None,
        "update_p50_us": update_us["update_median_us"], "update_p99_us": update_us["update_p99_us"],
        "update_max_us": update_us["update_max_us"],
        "vision_frames_received": None if vision is None else vision.counters.received,
        "vision_frames_processed": None if vision is None else vision.counters.processed,
        "vision_frames_dropped": None if vision is None else vision.counters.dropped,
        "vision_latency_p99_ms": None if vision is None else _p99_ms(vision.counters.latency),
        "recognition_steps": None if recognition is None else recognition.counters.steps,
        "recognition_steps_missed": None if recognition is None else recognition.counters.missed,
        # the worker's jobs (features, window, forward pass): what a missed step waited for
        "recognition_job_p99_ms": None if recognition is None else _p99_ms(recognition.durations),
        "recognition_job_max_ms": None if recognition is None or not recognition.durations
        else max(recognition.durations) * 1e3,
    }


def _p99_ms(seconds: array) -> float | None:
    """The 99th percentile of durations in s, in ms (None for none)."""
    return float(np.percentile(np.frombuffer(seconds, dtype=float), 99) * 1e3) if seconds else None


def _task_report(figures: dict, timing: dict) -> list[str]:
    lines = []
    if figures.get("throw_sequence") is not None:
        done = "the suture done" if figures["suture_done"] else "the suture not done"
        lines.append(f"throws completed: {figures['throws_completed']} ({done}; the {figures['throw_sequence']}'s "
                     f"throw sequence); per throw s: " + ", ".join(
                         f"{t['throw']}: {t['seconds']:.1f}" if t["seconds"] is not None else f"{t['throw']}: -"
                         for t in figures["throw_times_s"]))
        lines.append("per surgeme s: " + (", ".join(f"{k} {v:.1f}" for k, v in figures["surgeme_times_s"].items()) or "-"))
    lam = figures.get("lambda")
    if lam is not None and lam["ticks"]:
        lines.append(f"lambda mean {lam['mean']:.3f}, at floor {lam['at_floor']:.3f}; per axis mean "
                     f"{[round(v, 3) for v in lam['axis_mean']]}, at floor {[round(v, 3) for v in lam['axis_at_floor']]}")
    if figures.get("online_accuracy") is not None:
        lines.append(f"online accuracy {figures['online_accuracy']:.3f} over {figures['online_accuracy_scored_s']:.1f} s")
    lines.append("  ".join(f"{key} {value:.4g}" if isinstance(value, float) else f"{key} {value}"
                           for key, value in timing.items()))
    return lines


def _report(figures: dict, timing: dict) -> str:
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
    lines += _task_report(figures, timing)
    if figures["lost"]:
        lines.append(f"lost: {', '.join(figures['lost'])}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    check_seconds("--duration", args.duration, MAX_DURATION)
    check_seconds("--master-deadline", args.master_deadline, MAX_MASTER_DEADLINE)
    if args.realtime is not None and not 2 <= args.realtime <= MAX_PRIORITY:
        raise BadInput(f"--realtime: expected a SCHED_FIFO priority from 2 to {MAX_PRIORITY}, got {args.realtime}")
    try:
        path = bench_path(args.bench)
        bench = load_bench(path)
    except (FileNotFoundError, BenchError) as error:
        raise BadInput(str(error)) from None
    if args.timeline is not None:
        load_timeline(args.timeline)  # read again at the end: emulate keeps it up to date
    with can_log_on_one_line(), live_view(args.live, budget=None) as live:
        return _run(args, path, bench, live)


def timeline_path(args: argparse.Namespace, bench: Path) -> Path | None:
    """--timeline, or emulate's default beside the bench file (NAME.timeline.json) if it is there."""
    if args.timeline is not None:
        return args.timeline
    beside = timeline_beside(bench)
    return beside if beside.exists() else None


MAX_PRIORITY = 99


class Realtime:
    """The 1 kHz loop's thread at SCHED_FIFO `priority`, every other thread of the process
    (marker tracking, the forward pass, the camera's reader) at `priority - 1`: the tick
    preempts them, and they preempt the host's ordinary work, so their results stay fresh
    enough for the camera watch. They stay real-time because of the GIL: a worker at normal
    priority preempted while it holds the GIL stalls the tick (measured: a 100 ms lateness,
    vision results 205 ms late at p99). A thread starts with its creator's policy, so
    `demote()` (called once a second, the loop's housekeeping) moves the threads started since.
    OpenCV's own pool threads are not Python threads (`demote` cannot see them) and would run
    one marker detection on every core at the tick's priority, starving whatever else the
    host runs (emulate's physics); so OpenCV runs single-threaded, in the worker's thread.
    Linux only, root or CAP_SYS_NICE; BadInput when the OS refuses."""

    def __init__(self, priority: int) -> None:
        self.priority = priority
        self._demoted: set[int] = set()

    def __enter__(self) -> "Realtime":
        self._before = os.sched_getscheduler(0), os.sched_getparam(0)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        except (AttributeError, OSError) as error:
            raise BadInput(f"--realtime {self.priority}: the OS refused SCHED_FIFO ({error}); it needs Linux and "
                           "root or CAP_SYS_NICE (chrt -f works as a check)") from None
        self._main = threading.get_native_id()
        cv2.setNumThreads(1)
        self.demote()
        return self

    def demote(self) -> None:
        for thread in threading.enumerate():
            tid = thread.native_id
            if tid is not None and tid != self._main and tid not in self._demoted:
                with suppress(OSError):  # a thread that ended meanwhile
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority - 1))
                self._demoted.add(tid)

    def __exit__(self, *exc: object) -> None:
        os.sched_setscheduler(0, *self._before)


def _run(args: argparse.Namespace, path: Path, bench: BenchConfig, live: LiveView | None = None) -> int:
    clock = MonotonicClock()
    clock_origin = time.monotonic() - clock.now()  # the controller's time 0 on the host's monotonic clock
    with ExitStack() as resources:
        try:
            controller = build_system(bench, clock, resources)
        except DeviceOpenError as error:
            print(f"ciac-harness controller: could not open {error}")
            return ExitStatus.BAD_INPUT
        except BenchError as error:
            raise BadInput(f"{path}: {error}") from None
        print(f"controller on bench {bench.name!r} ({path}): " + ", ".join(
            f"PSM{arm} <- {master.describe()}, bus {psm.describe()}" for arm, master, psm in bench.arms()), flush=True)
        addresses = {}
        for arm, master, psm in bench.arms():
            master_name, psm_name = device_names(arm)
            addresses |= {master_name: master.describe(), psm_name: psm.describe()}
        priority = resources.enter_context(Realtime(args.realtime)) if args.realtime is not None else None
        caught_up = catch_up(controller, clock)
        print(f"read the devices' backlog of the setup in {caught_up:.2f} s", flush=True)
        task = TaskWatch(controller, bench)
        run = DryRun(controller, clock, PERIOD, say=lambda text: print(text, flush=True),
                     master_deadline=args.master_deadline, addresses=addresses,
                     view=ControllerView(controller, live) if live is not None else None, task=task)
        pacer = Pacer(clock, PERIOD)
        raised = None
        try:
            with interrupt_on_sigterm(), quiet_gc() as collect:
                def housekeeping() -> None:
                    collect()
                    if priority is not None:
                        priority.demote()

                pacer.run(run.tick, duration=args.duration, stop=run.stop, housekeeping=housekeeping)
        except KeyboardInterrupt:
            print("interrupted")
        except (can.CanError, OSError) as error:  # a client let a dead link raise (see the report)
            raised = f"{type(error).__name__}: {error}".split("Traceback")[0].strip()
        stopped_by = run.stopped_by or raised
        if stopped_by is not None:
            print(f"the control loop stopped: {stopped_by}", flush=True)
        for link in controller.links.values():
            with suppress(can.CanError, OSError):
                link.psm.disable()
        end = clock.now()
        timeline_file = timeline_path(args, path)
        timeline = load_timeline(timeline_file) if timeline_file is not None else None
        device_figures = run.figures()
        timing = timing_figures(pacer, controller, device_figures)
        figures = {"bench": str(path), "duration_s": round(end, 3), "timeline": None if timeline_file is None
                   else str(timeline_file), **pacer.figures(), **device_figures, "stopped_by": stopped_by,
                   **task.figures(end, timeline, clock_origin), **timing}
    print(_report(figures, timing))
    if args.json:
        write_atomic(args.json, json.dumps(figures, indent=2).encode())
    if stopped_by is not None:
        return ExitStatus.DEVICE_LOST
    faulted = any(arm["supervisor"] == "FAULT" for arm in figures["arms"].values())
    unfinished = task.throws is not None and not task.done
    return ExitStatus.FAILED if faulted or unfinished else ExitStatus.DONE
