"""Dry runs at wall-clock rate: the emulated dVRK as loopback services, and the pacing loop.

This is the one module where the wall clock and sleep are allowed, because a dry run is
about real time: a person runs `ciac-harness emulate` in one terminal and the production
controller (`ciac-harness controller --bench ...`) in another. Scenarios never import it.

`EmulatedDvrk` holds both PSMs in one pybullet world, each on an in-process python-can
bus (`ciac-lockstep`: python-can's `virtual` semantics without its deep copy and locking
queue per frame; every bus on it is stepped by this loop's thread) that a
`SocketcandServer` exposes on 127.0.0.1 (channels psm1 and psm2), and both sigma.7
masters as `RealtimeSigma7Service`s streaming a simulated hand at 1 kHz. `step(now)`
streams both masters, servoes both arms, steps the physics and pumps the bus bridge; a
`Pacer` calls it every millisecond of the monotonic clock, in one thread. (The masters
had threads of their own; waiting for the GIL while the physics stepped, their streams
went silent for 10-20 ms at a time on a busy machine, past the controller's 30 ms
watchdog now and then.) When the last
controller leaves an arm's bus the arm is power-cycled (BOOT, then DISABLED), so the next
dry run starts from a clean arm; a real arm would stay in FAULT until acknowledged.
With a live view (`harness.live`) the step also streams the arms' frames, joints and
states at 20 Hz of wall time, and the "foxglove" hand lets a person drive both masters
from Foxglove's Teleop panel (`harness.foxglove_hand`). The start joints and the
hands can be given instead (`harness.emulate_suture` serves the suture so: its start
pose, its operator on both masters).
"""
from __future__ import annotations

import contextlib
import functools
import gc
import itertools
import signal
import sys
import threading
import time
from array import array
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can
import numpy as np

from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.bench import PAIRS, BenchConfig, CanBusConfig, PsmCanConfig, Sigma7TcpMaster
from controller.teleop import TeleopMapping
from firmware_io.clock import Clock, MonotonicClock
from firmware_io.sigma7 import Buttons, Sigma7State
from foxglove.messages import FrameTransforms
from harness.cli_defaults import FOXGLOVE_HAND
from harness.emulators.cable_stretch import CableStretch, CableStretchConfig
from harness.emulators.latency import LinkImpairment
from harness.emulators.psm import EmulatedPsm, PsmWorld
from harness.emulators.sigma7 import RealtimeSigma7Service
from harness.emulators.socketcand_server import SocketcandServer
from harness.foxglove_channels import transform
from harness.foxglove_hand import FoxgloveHand
from harness.live import LiveView
from harness.operators.min_jerk import Submovement
from harness.lockstep.rig import aim_joints, hand_state
from harness.scene import PARKED_TIPS, Scene

PERIOD = 0.001
STATUS_EVERY = 5.0
LIVE_PERIOD = 0.05  # s of wall time between live-view updates (20 Hz)
_run_ids = itertools.count()


#: s a thread may hold the GIL while the 1 kHz loop's thread waits for it (see `Pacer`)
GIL_SLICE = 2e-4
#: s a thread waits for the GIL while the loop's thread runs a tick (Python's default)
TICK_SLICE = 5e-3
#: s of the loop's clock between two calls of its housekeeping (`Pacer.run`)
HOUSEKEEPING_EVERY = 1.0


class Pacer:
    """Calls `step(now)` once per `period` of `clock`, sleeping between deadlines.

    A tick that starts more than one period late has missed at least one deadline: it
    counts as an overrun and the schedule restarts from it, never bursting to catch up.
    Lateness of every tick is kept (8 bytes a tick) for the end-of-run figures.

    The interpreter's switch interval, how long a thread waiting for the GIL lets the
    holder run before it forces a hand-over, is switched twice a tick. Between ticks it is
    `GIL_SLICE` instead of Python's 5 ms: a thread beside the loop (a worker, a live
    view's server) that runs Python holds the GIL that long before the waking loop
    thread gets it, which at 5 ms is five missed deadlines. During a tick it is
    `TICK_SLICE`: a worker that wants the GIL waits for the tick to end (the tick sleeps
    within a period) instead of forcing the loop's thread out every 0.2 ms and holding
    the GIL as long again. The tick's own socket calls keep the GIL (firmware_io.socket_io),
    so its sleep is its one hand-over.
    """

    def __init__(self, clock: Clock, period: float = PERIOD, sleep: Callable[[float], None] = time.sleep) -> None:
        if not period > 0:
            raise ValueError(f"period must be positive, got {period!r}")
        self.clock, self.period, self._sleep = clock, period, sleep
        self.ticks = 0
        self.overruns = 0
        self.lateness = array("d")

    def run(self, step: Callable[[float], None], duration: float | None = None,
            stop: threading.Event | None = None, housekeeping: Callable[[], None] | None = None) -> None:
        """Until `duration` s have passed, `stop` is set, or the caller is interrupted;
        `housekeeping` (a garbage collection: `quiet_gc`) runs after a tick once every
        `HOUSEKEEPING_EVERY` s, before the sleep to the next deadline."""
        before = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SLICE)
        try:
            self._run(step, duration, stop, housekeeping)
        finally:
            sys.setswitchinterval(before)

    def _run(self, step: Callable[[float], None], duration: float | None, stop: threading.Event | None,
             housekeeping: Callable[[], None] | None) -> None:
        clock, period, switch = self.clock, self.period, sys.setswitchinterval
        anchor, n = clock.now(), 0
        chores_due = anchor + HOUSEKEEPING_EVERY  # deadline n is anchor + n * period: no drift from summing periods
        end = None if duration is None else anchor + duration
        while stop is None or not stop.is_set():
            now = clock.now()
            if end is not None and now >= end:
                return
            deadline = anchor + n * period
            if now < deadline:
                self._sleep(deadline - now)
                continue
            late = now - deadline
            if late > period:
                self.overruns += 1
                anchor, n = now, 0
            self.lateness.append(late)
            switch(TICK_SLICE)
            try:
                step(now)
            finally:
                switch(GIL_SLICE)
            self.ticks += 1
            n += 1
            if housekeeping is not None and now >= chores_due:
                housekeeping()
                chores_due = now + HOUSEKEEPING_EVERY

    def figures(self) -> dict[str, float | int]:
        late = np.frombuffer(self.lateness, dtype=float) if self.ticks else np.zeros(1)
        return {"ticks": self.ticks, "overruns": self.overruns,
                "late_median_us": float(np.median(late) * 1e6), "late_p99_us": float(np.percentile(late, 99) * 1e6),
                "late_max_us": float(late.max() * 1e6)}


@contextlib.contextmanager
def quiet_gc() -> Iterator[Callable[[], None]]:
    """No automatic garbage collection inside the block: what setup built (torch, the model,
    OpenCV, pybullet's world, about 300,000 objects; a full collection of it took 270 ms
    here) is frozen out of the collector's sight (`gc.freeze`), and the loop calls the
    yielded `collect` at a moment it chooses (a young-generation pass, up to 3.4 ms under
    load). Restored on the way out. Both 1 kHz loops use it: the controller's dry run (with
    gc.freeze alone, the collector left on, 2 of 5 two-process test runs passed, the others
    faulting on a 50 ms tick just after both arms engaged; with this, 5 of 6: a small
    sample on a loaded machine, not a proof) and emulate's physics loop."""
    enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        yield lambda: gc.collect(0)
    finally:
        gc.unfreeze()
        if enabled:
            gc.enable()


@contextlib.contextmanager
def interrupt_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM ends a long-running command as Ctrl-C does (cleanly)."""

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class WanderingHand:
    """A present operator's hand drifting between seeded points by minimum-jerk moves and rests."""

    def __init__(self, seed: int, rotation: np.ndarray = np.eye(3), radius: float = 0.015,
                 move_s: tuple[float, float] = (1.0, 2.0),
                 rest_s: tuple[float, float] = (0.3, 1.0), gripper: float = 0.3) -> None:
        self._rng = np.random.default_rng(seed)
        self.rotation = rotation  # held aligned with the tool, so that teleoperation engages
        self.radius, self.move_s, self.rest_s, self.gripper = radius, move_s, rest_s, gripper
        self._move = Submovement(0.0, 1.0, np.zeros(3), np.zeros(3))
        self._rest = 0.0

    def _next(self) -> None:
        start = self._move.end + self._rest
        origin = self._move.origin + self._move.displacement
        goal = self._rng.uniform(-self.radius, self.radius, size=3)
        self._move = Submovement(start, float(self._rng.uniform(*self.move_s)), origin, goal - origin)
        self._rest = float(self._rng.uniform(*self.rest_s))

    def __call__(self, now: float) -> Sigma7State:
        while now >= self._move.end + self._rest:
            self._next()
        position, velocity = self._move.at(now)
        return hand_state(position, velocity, self.gripper, rotation=self.rotation)


def still_hand(seed: int, rotation: np.ndarray = np.eye(3)) -> Callable[[float], Sigma7State]:
    """A present hand that does not move, aligned with its tool (the seed is unused)."""
    state = hand_state(np.zeros(3), np.zeros(3), rotation=rotation)
    return lambda now: state


#: what a master streams: its state at a time of the service's clock
HandStream = Callable[[float], Sigma7State]
HANDS: dict[str, Callable[[int, np.ndarray], HandStream]] = {"wander": WanderingHand, "still": still_hand}


@dataclass(frozen=True)
class EmulatePorts:
    """Where the services listen on 127.0.0.1 (0: any free port)."""

    right: int = 0
    left: int = 0
    socketcand: int = 0
    camera: int = 0  # the endoscope's MJPEG stream (served with a scenario only)

    @classmethod
    def of(cls, bench: BenchConfig) -> EmulatePorts:
        """The ports a bench file names (both PSMs on one socketcand server)."""
        buses = {bench.psms[name].bus.kwargs()["port"] for _, name in PAIRS.values()}
        if len(buses) != 1:
            raise ValueError(f"emulate serves both PSM buses from one socketcand port, the bench names {buses}")
        return cls(bench.masters["right"].port, bench.masters["left"].port, int(buses.pop()))


def parked_joints(scene: Scene) -> dict[int, np.ndarray]:
    """Per arm, the joints that put its tool tip at `PARKED_TIPS` with the wrist straight."""
    return {arm: aim_joints((np.linalg.inv(scene.T_world_psm(arm)) @ np.append(PARKED_TIPS[arm], 1.0))[:3])
            for arm in PAIRS}


def aligned_rotations(scene: Scene, joints: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
    """Per arm, the master rotation aligned with its tool at `joints`, through the mapping
    the controller uses (teleoperation engages only with the two aligned)."""
    return {arm: aligned_master_rotation(TeleopMapping(scene.T_camera_psm(arm)[:3, :3].T).R_psm_master,
                                         kinematics.forward(joints[arm])) for arm in PAIRS}


class EmulatedDvrk:
    """Both PSMs behind a socketcand server and both masters streaming, all on loopback."""

    def __init__(self, ports: EmulatePorts = EmulatePorts(), hand: str = "wander", seed: int = 1,
                 scene: Scene | None = None, clock: Clock | None = None,
                 note: Callable[[str], None] = lambda text: None, live: LiveView | None = None,
                 joints: dict[int, np.ndarray] | None = None, hands: dict[str, HandStream] | None = None,
                 master_link: LinkImpairment | None = None) -> None:
        """`joints` (arm -> 6 joints) overrides the parked start pose; `hands` (side -> what
        that master streams) overrides `hand`; `master_link` is the sigma.7 links'
        impairment (default: the paper's 50 ms)."""
        if hands is None and hand not in HANDS and hand != FOXGLOVE_HAND:
            raise ValueError(f"unknown hand {hand!r}; known: {', '.join([*HANDS, FOXGLOVE_HAND])}")
        if hands is None and hand == FOXGLOVE_HAND and live is None:
            raise ValueError("the foxglove hand follows a live view's clients: it needs a live view")
        self.live = live
        self._next_live = 0.0
        self.scene = scene or Scene()
        self.clock = clock or MonotonicClock()
        self.note = note
        self.world = PsmWorld(self.scene)
        self.psms: dict[int, EmulatedPsm] = {}
        self._device_buses: list[can.BusABC] = []
        joints = joints or parked_joints(self.scene)
        channels = {}
        run = next(_run_ids)
        for arm, (_, name) in PAIRS.items():
            channel = f"ciac-emulate{run}-{name}"
            bus = can.Bus(interface="ciac-lockstep", channel=channel, fd=True)
            self._device_buses.append(bus)
            psm = EmulatedPsm(self.world, arm, bus, cable_stretch=CableStretch(CableStretchConfig(seed=seed * 10 + arm)))
            psm.reset_joints(joints[arm], jaw=0.3)
            self.psms[arm] = psm
            channels[name] = functools.partial(can.Bus, interface="ciac-lockstep", channel=channel, fd=True)
        self.socketcand = SocketcandServer(channels, port=ports.socketcand)
        if hands is None:
            rotations = aligned_rotations(self.scene, joints)
            hands = {side: (FoxgloveHand(live, side, rotations[arm], self.clock.now) if hand == FOXGLOVE_HAND
                            else HANDS[hand](seed * 10 + arm, rotations[arm])) for arm, (side, _) in PAIRS.items()}
        self.hands = hands
        self.masters = {
            side: RealtimeSigma7Service(self.hands[side], impairment=master_link, port=getattr(ports, side),
                                        seed=seed * 10 + arm)
            for arm, (side, _) in PAIRS.items()
        }
        self._sessions = dict.fromkeys(channels, 0)
        self._next_status = STATUS_EVERY
        self._streaming: list[RealtimeSigma7Service] = []

    def start(self) -> BenchConfig:
        """Listen everywhere and start streaming; the bench that reaches these services.

        OSError (a port in use) after closing whatever had started.
        """
        try:
            self.socketcand.start()
            for service in self.masters.values():
                service.start()  # then stepped by `step`, on this loop's thread
                self._streaming.append(service)
        except OSError:
            self.close()
            raise
        return self.bench()

    def bench(self) -> BenchConfig:
        host, port = self.socketcand.address
        masters = {side: Sigma7TcpMaster(backend="sigma7-tcp", host=s.server.address[0], port=s.server.address[1])
                   for side, s in self.masters.items()}
        psms = {
            name: PsmCanConfig(
                backend="psm-can",
                bus=CanBusConfig(interface="ciac-socketcand", host=host, port=port, channel=name),
                R_camera_psm=tuple(tuple(row) for row in (np.round(self.scene.T_camera_psm(arm)[:3, :3], 12) + 0.0).tolist()),
            )
            for arm, (_, name) in PAIRS.items()
        }
        return BenchConfig(name="emulated", description="ciac-harness emulate on 127.0.0.1", masters=masters, psms=psms)

    def step(self, now: float) -> None:
        """One millisecond: both masters stream, both arms servo, the physics steps, the bus
        bridge delivers."""
        for service in self._streaming:
            service.tick(now)
        for psm in self.psms.values():
            psm.update(now, PERIOD)
        self.world.step()
        for arm, (_, name) in PAIRS.items():  # after the arms read what the last pump delivered
            sessions = self.socketcand.sessions(name)
            if sessions == 0 < self._sessions[name]:
                psm = self.psms[arm]
                was = psm.state + (f" {psm.fault_code}" if psm.state == "FAULT" else "")
                psm.reboot(now)
                self.note(f"{now:8.3f} s  PSM{arm}: its controller left (arm was {was}); power-cycled for the next one")
            self._sessions[name] = sessions
        self.socketcand.pump(now)
        if self.live is not None and now >= self._next_live:
            self._next_live = now + LIVE_PERIOD
            self._publish(now)
        if now >= self._next_status:
            self._next_status += STATUS_EVERY
            self.note(f"{now:8.3f} s  {self.status()}")

    def _publish(self, now: float) -> None:
        """The arms and the Foxglove hands to the live view, at wall-clock time."""
        frames = [transform(now, "world", "camera", self.scene.T_world_camera),
                  transform(now, "world", "task", self.scene.T_world_task)]
        for arm, psm in self.psms.items():
            T_world_base = self.scene.T_world_psm(arm)
            frames += [transform(now, "world", f"psm{arm}_base", T_world_base),
                       transform(now, f"psm{arm}_base", f"psm{arm}_tool", np.linalg.inv(T_world_base) @ psm.tool_pose_world())]
            self.live.publish(f"/psm{arm}/true_js", now, {"position": psm.true_joint_positions().tolist()})
            self.live.publish(f"/psm{arm}/state", now, {"state": psm.state})
        self.live.publish_foxglove("/tf", now, FrameTransforms(transforms=frames))
        for side, hand in self.hands.items():
            if isinstance(hand, FoxgloveHand):
                state = hand(now)
                self.live.publish(f"/master_{side}/hand", now, {"position": state.position.tolist(),
                                                                "presence": bool(state.buttons & Buttons.PRESENCE)})

    def status(self) -> str:
        arms = "  ".join(f"PSM{arm} {psm.state}" for arm, psm in self.psms.items())
        masters = "  ".join(f"{side} {'connected' if s.server.client_connected else 'waiting'}"
                            for side, s in self.masters.items())
        return f"{arms}  |  masters {masters}  |  bus sessions {self.socketcand.sessions()}{self.refusals()}"

    def refusals(self) -> str:
        """The connections the services turned away, by service and reason ('' if none)."""
        refused = {f"sigma.7 {side} (a controller was connected)": s.server.refused for side, s in self.masters.items()}
        refused |= {f"socketcand ({reason})": n for reason, n in self.socketcand.refused.items()}
        shown = ", ".join(f"{n} {what}" for what, n in refused.items() if n)
        return f"  |  refused {shown}" if shown else ""

    def close(self) -> None:
        for service in self.masters.values():
            service.stop()  # started or not
        self._streaming.clear()
        self.socketcand.close()
        for bus in self._device_buses:
            bus.shutdown()
        self.world.close()
