"""The dry-run service: pacing (on a simulated clock), the simulated hand, the bench it serves,
and one in-process dry run of the production controller against it (wall clock inside the
service only; nothing about time is asserted)."""
import gc
import sys
import threading
import weakref
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import pytest

from controller.assembly import build_controller
from controller.bench import load_bench
from firmware_io.clock import MonotonicClock, SimulatedClock
from firmware_io.sigma7 import Buttons
from harness.dry_run import DryRun
from harness import emulate
from harness.emulate import GIL_SLICE, TICK_SLICE, EmulatedDvrk, EmulatePorts, Pacer, WanderingHand, quiet_gc

BUNDLED = Path(__file__).resolve().parent.parent / "harness" / "benches" / "emulated.yaml"


def _simulated_pacer(period=0.001):
    clock = SimulatedClock()
    return clock, Pacer(clock, period, sleep=lambda s: clock.advance(max(s, 1e-9)))  # at least 1 ns: a float sum of periods can fall 1e-18 s short of a deadline


def test_the_pacer_steps_once_per_period_and_never_bursts_after_an_overrun():
    clock, pacer = _simulated_pacer()
    calls = []

    def step(now):
        calls.append(now)
        if len(calls) == 5:
            clock.advance(0.0035)  # a slow tick: three and a half deadlines missed

    pacer.run(step, duration=0.0125)
    assert calls[:5] == pytest.approx([0.0, 0.001, 0.002, 0.003, 0.004])
    assert calls[5] == pytest.approx(0.0075)  # late, and then no catching up:
    assert np.diff(calls[5:]) == pytest.approx([0.001] * (len(calls) - 6))
    assert pacer.ticks == len(calls) == 10 and pacer.overruns == 1
    figures = pacer.figures()
    assert figures["late_max_us"] == pytest.approx(2500.0) and figures["late_median_us"] == pytest.approx(0.0)


def test_a_worker_waits_for_the_tick_and_the_tick_waits_little_for_a_worker():
    clock = SimulatedClock()
    inside, between = [], []

    def sleep(seconds):
        between.append(sys.getswitchinterval())
        clock.advance(seconds)

    before = sys.getswitchinterval()
    Pacer(clock, 0.001, sleep=sleep).run(lambda now: inside.append(sys.getswitchinterval()), duration=0.005)
    assert inside == pytest.approx([TICK_SLICE] * 5) and between == pytest.approx([GIL_SLICE] * len(between))
    assert len(between) >= 5 and sys.getswitchinterval() == before  # restored when the loop ends


def test_the_pacer_does_its_housekeeping_every_so_often_after_a_tick(monkeypatch):
    monkeypatch.setattr(emulate, "HOUSEKEEPING_EVERY", 0.003)  # 1 s in use; 3 ticks here
    clock, pacer = _simulated_pacer()
    chores = []
    pacer.run(lambda now: None, duration=0.0105, housekeeping=lambda: chores.append(clock.now()))
    assert chores == pytest.approx([0.003, 0.006, 0.009])  # right after that tick, before its sleep


def test_quiet_gc_collects_only_when_asked_and_restores_the_collector():
    assert gc.isenabled()
    with quiet_gc() as collect:
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        cycle = []
        cycle.append(cycle)
        alive = weakref.ref(_Node(cycle))
        assert alive() is not None  # a cycle stays while nobody collects
        collect()
        assert alive() is None
    assert gc.isenabled() and gc.get_freeze_count() == 0


class _Node:
    def __init__(self, other):
        self.me, self.other = self, other


def test_the_pacer_stops_when_told():
    clock, pacer = _simulated_pacer()
    stop = threading.Event()
    pacer.run(lambda now: stop.set() if now >= 0.003 else None, stop=stop)
    assert pacer.ticks == 4 and pacer.overruns == 0


def test_the_wandering_hand_is_seeded_smooth_present_and_bounded():
    times = np.arange(0.0, 12.0, 0.002)
    a, b, c = WanderingHand(3), WanderingHand(3), WanderingHand(4)
    states = [a(t) for t in times]  # time only moves forward for a hand
    pa = np.array([s.position for s in states])
    va = np.array([s.linear_velocity for s in states])
    assert np.array_equal(pa, np.array([b(t).position for t in times]))
    assert not np.allclose(pa, np.array([c(t).position for t in times]))
    assert np.abs(pa).max() <= 0.015 and np.ptp(pa, axis=0).min() > 0.01  # it wanders, inside its box
    np.testing.assert_allclose(np.gradient(pa, 0.002, axis=0), va, atol=2e-4)  # velocity is the derivative
    assert np.abs(np.diff(pa, axis=0)).max() < 0.05 * 0.002  # no jumps: under 5 cm/s
    state = a(12.0)
    assert Buttons.PRESENCE in state.buttons and not state.clutch and state.gripper_angle == 0.3


def test_emulate_serves_the_bundled_bench_file():
    dvrk = EmulatedDvrk(EmulatePorts(), hand="still")
    try:
        served = dvrk.start()
    finally:
        dvrk.close()
    bundled = load_bench(BUNDLED)
    ports = EmulatePorts.of(bundled)
    assert ports == EmulatePorts(47301, 47302, 29536)
    relabelled = served.model_copy(update={
        "masters": {side: m.model_copy(update={"port": getattr(ports, side)}) for side, m in served.masters.items()},
        "psms": {name: p.model_copy(update={"bus": p.bus.model_copy(update={"port": ports.socketcand})})
                 for name, p in served.psms.items()},
    })
    assert relabelled == bundled  # same devices, channels, rotations and settings; only the ports differ


@pytest.fixture
def fast_thread_switching():
    """Two 1 kHz loops share this process: switch the GIL every 0.2 ms instead of every 5 ms."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(0.0002)
    yield
    sys.setswitchinterval(before)


def _dry_run(bench, seconds):
    clock = MonotonicClock()
    with ExitStack() as resources:
        controller = build_controller(bench, clock, resources)
        run = DryRun(controller, clock, say=lambda text: None)
        Pacer(clock).run(run.tick, duration=seconds)
        for link in controller.links.values():
            link.psm.disable()
        return run.figures()


def test_the_production_controller_enables_both_arms_against_the_service(fast_thread_switching):
    notes = []
    dvrk = EmulatedDvrk(EmulatePorts(), hand="wander", seed=2, note=notes.append)
    bench = dvrk.start()
    stop = threading.Event()
    service = threading.Thread(target=Pacer(dvrk.clock).run, args=(dvrk.step,), kwargs={"stop": stop})
    service.start()
    try:
        first = _dry_run(bench, 1.0)
        alive = threading.Event()
        for _ in range(2000):  # the service notices both controllers left and power-cycles the arms
            if sum("power-cycled" in n for n in notes) == 2:
                break
            alive.wait(0.001)
        second = _dry_run(bench, 1.0)  # and a second controller finds clean arms again
    finally:
        stop.set()
        service.join()
        dvrk.close()
    for figures in (first, second):
        enabled = {(e["arm"], e["state"]) for e in figures["safety_events"]}
        assert {(1, "ENABLED"), (2, "ENABLED")} <= enabled
        for arm in figures["arms"].values():
            assert arm["master"]["accepted"] > 100 and arm["master"]["rejected"] == {}
            assert arm["psm"]["ticks_with_fresh_state"] > 50 and arm["psm"]["rejected"] == {}
    cycled = [n.split("PSM")[1][0] for n in notes if "power-cycled" in n]
    assert set(cycled[:2]) == {"1", "2"}
    assert dvrk.socketcand.rejected == {}
