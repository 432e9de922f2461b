"""The emulated dVRK on its real transports, with the production controller attached.

Assembly only: one pybullet world with both PSMs, each behind its own python-can
bus (in-process); one TCP server per sigma.7 on 127.0.0.1 with the controller's real
`Sigma7Client` connected to it; the endoscope's delayed feed; the controller built exactly
as the lab builds it, by `controller.system.build_system` from a bench that describes
these devices and what the scenario and the task add (`harness.lockstep.scenario_bench`).
`Rig.tick(now, period, hands)` advances every part by one lock-step tick.
"""
from __future__ import annotations

import itertools
from array import array
from contextlib import ExitStack
from dataclasses import dataclass, field
from time import perf_counter

import can
import numpy as np

from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.bench import PAIRS, BenchConfig, BenchError, CanBusConfig, PsmCanConfig, Sigma7TcpMaster, TeleopSettings
from controller.controller import Controller
from controller.system import build_system
from controller.workers import LOCKSTEP
from firmware_io.clock import SimulatedClock
from firmware_io.psm_bus import PsmClient
from firmware_io.sigma7 import Buttons, Sigma7Client, Sigma7State
from harness.emulators.can_link import ImpairedBus
from harness.emulators.cable_stretch import CableStretch, CableStretchConfig
from harness.emulators.psm import IDLE_SPIN, EmulatedPsm, PsmWorld
from harness.emulators.latency import LinkImpairment
from harness.emulators.sigma7 import EmulatedSigma7Server, controller_bytes_unread, settle
from harness.exit_status import BadInput
from harness.jobs.pool import in_pool_worker
from harness.lockstep.camera_link import DelayedFrames
from harness.lockstep.camera_process import CameraWorker, can_start
from harness.lockstep.cpu_use import CAMERA_PROCESS, RunCpu
from harness.lockstep.scenario_bench import TaskBench, in_camera, scenario_bench
from harness.lockstep.settings import ScenarioBase

#: the arms, in the order of `controller.bench.PAIRS` (right hand: PSM1, left hand: PSM2)
ARMS = tuple(PAIRS)
_channel_ids = itertools.count()
_LEVEL = np.eye(3)  # a hand held level
_LEVEL.flags.writeable = False
_STILL = np.zeros(3)
_STILL.flags.writeable = False
_PRESENT, _PRESENT_CLUTCHED = Buttons.PRESENCE, Buttons.PRESENCE | Buttons.CLUTCH  # built once, not per hand state


def aim_joints(p_base: np.ndarray) -> np.ndarray:
    """Joints that put the tool tip at `p_base` (PSM base frame) with the wrist straight."""
    distance = float(np.linalg.norm(p_base))
    s = p_base / distance
    q = np.zeros(6)
    q[0] = np.arctan2(s[0], -s[2])
    q[1] = -np.arcsin(s[1])
    q[2] = distance - (kinematics.DH_TABLE[2][2] + kinematics.DH_TABLE[3][2] + kinematics.DH_TABLE[5][1])
    return q


def hand_state(position: np.ndarray, velocity: np.ndarray, gripper: float = 0.3, clutch: bool = False,
               rotation: np.ndarray = _LEVEL) -> Sigma7State:
    """A sigma.7 state for a present hand at `position` (master frame), held at `rotation`
    (level by default; `aligned_hands` gives the one aligned with the tool)."""
    buttons = _PRESENT_CLUTCHED if clutch else _PRESENT
    return Sigma7State(
        position=position, rotation=rotation, linear_velocity=velocity, angular_velocity=_STILL,
        gripper_angle=gripper, gripper_velocity=0.0, buttons=buttons,
    )


def aligned_hands(rig: Rig, joints: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
    """Per arm, the hand orientation aligned with the tool at `joints` (what the operator holds).

    The supervisor engages teleoperation only with the master within 5 degrees of the
    tool (controller.alignment); the simulated operator aligns its hand before it starts,
    as a dVRK user does, and then holds that orientation."""
    return {arm: aligned_master_rotation(rig.controller.links[arm].mapping.R_psm_master,
                                         kinematics.forward(joints[arm])) for arm in ARMS}


@dataclass
class TickProfile:
    """Wall time of each part of every tick, for `ciac-harness bench` (never for tests), the
    workers' time per job beside the tick (`workers`, when the run ends), and the run's CPU
    time by thread and process (`cpu`: the episode starts and stops it around its loop)."""

    masters: list[float] = field(default_factory=list)
    physics: list[float] = field(default_factory=list)  # servo cycles and the step (beside: the wait for it)
    controller: list[float] = field(default_factory=list)
    camera: list[float] = field(default_factory=list)  # the camera's step (inline: drawing; else planning, sending)
    task: list[float] = field(default_factory=list)  # the operator's hands, the task's metrics and records
    tick: list[float] = field(default_factory=list)  # the whole tick
    render: array = field(default_factory=lambda: array("d"))  # per frame drawn in the camera process
    detect: array = field(default_factory=lambda: array("d"))  # per frame tracked (worker thread or camera process)
    recognition: array = field(default_factory=lambda: array("d"))  # per 20 Hz sample the recogniser's worker took
    cpu: RunCpu = field(default_factory=RunCpu)

    def add(self, masters: float, physics: float, controller: float) -> None:
        self.masters.append(masters)
        self.physics.append(physics)
        self.controller.append(controller)

    def around(self, camera: float, task: float, tick: float) -> None:
        """The episode's parts of the tick around `Rig.tick`."""
        self.camera.append(camera)
        self.task.append(task)
        self.tick.append(tick)

    def workers(self, controller: Controller, camera: CameraWorker | None) -> None:
        """The workers' times, once the run (and the camera process) has ended."""
        if camera is not None:
            self.render, self.detect = camera.draw_s, camera.track_s
            self.cpu.add_process(CAMERA_PROCESS, camera.cpu_s)
        elif controller.vision is not None:
            self.detect = controller.vision.durations
        if controller.recognition is not None:
            self.recognition = controller.recognition.durations


@dataclass
class Rig:
    clock: SimulatedClock
    world: PsmWorld
    emulated_psms: dict[int, EmulatedPsm]
    servers: dict[int, EmulatedSigma7Server]
    clients: dict[int, Sigma7Client]
    psm_clients: dict[int, PsmClient]
    device_buses: list[can.BusABC]
    controller: Controller
    resources: ExitStack  # everything opened, the emulators included: `close` closes it
    bench: BenchConfig  # what the controller was built from
    frames: DelayedFrames | None = None  # the controller's endoscope feed (C-IAC with the scenario's endoscope)
    impaired_buses: list[ImpairedBus] = field(default_factory=list)
    profile: TickProfile | None = None

    def tick(self, now: float, period: float, hands: dict[int, Sigma7State]) -> None:
        """One lock-step millisecond: masters publish, links deliver, PSMs servo, controller acts.

        The controller renders no force on the masters (the paper's sigma.7s are free), so
        nothing comes back on the TCP links to wait for."""
        profile = self.profile
        t0 = perf_counter() if profile else 0.0
        for arm, server in self.servers.items():
            client = self.clients[arm]
            server.publish(now, hands[arm])
            # the master reads the link only when the controller wrote to it or closed it
            server.pump(now, read=controller_bytes_unread(client, server) or client.fileno() < 0)
            settle(client, server)
        t1 = perf_counter() if profile else 0.0
        for bus in self.impaired_buses:
            bus.pump(now)
        for psm in self.emulated_psms.values():
            psm.update(now, period)
        world = self.world
        world.start_step()  # the controller needs only the STATE frames sent before it
        for bus in self.impaired_buses:
            bus.pump(now)
        t2 = perf_counter() if profile else 0.0
        try:
            self.controller.update(now, period)
        finally:
            t3 = perf_counter() if profile else 0.0
            world.finish_step()
        if profile:
            profile.add(t1 - t0, t2 - t1 + perf_counter() - t3, t3 - t2)

    def T_world_tip(self, arm: int) -> np.ndarray:
        """Ground truth of the tool tip in the world (pybullet), for metrics and the display."""
        return self.emulated_psms[arm].tool_pose_world()

    def tip_position(self, arm: int) -> np.ndarray:
        """The position of `T_world_tip` alone (no rotation matrix built: asked every tick)."""
        return np.array(self.world.tool_tip(arm)[0])

    def close(self) -> None:
        """The controller (its clients, buses and workers' threads), then the emulators."""
        self.resources.close()


def _step_thread_spin(feeds_camera: bool) -> float | None:
    """How the world steps beside the controller (`PsmWorld`'s `step_thread_spin`): inline
    (None) in a job pool's worker, whose runs fill the cores; else on a thread of its own,
    polling between steps (`IDLE_SPIN`) unless the controller reads the endoscope, whose
    camera process wants that core between steps (it draws and tracks at SCHED_IDLE beside
    the thread: a C-IAC suture ran at 1.25-1.55x with the thread polling, 1.73-2.00x with it
    sleeping, 1.36-1.44x stepping inline)."""
    if in_pool_worker() or not can_start():  # either kind of pool
        return None
    return 0.0 if feeds_camera else IDLE_SPIN


def build_rig(
    scenario: ScenarioBase, seed: int, start_joints: dict[int, np.ndarray], bus_interface: str = "ciac-lockstep",
    task: TaskBench = TaskBench(),
) -> Rig:
    """Start every emulator, then build the controller from a bench that points at them.

    The joint buses are python-can buses of `bus_interface`: the in-process lock-step bus
    by default (firmware_io/lockstep_bus.py: python-can's `virtual` semantics without its
    per-frame deep copy), or `virtual` itself; both carry the same bytes.

    The controller is built by `controller.system.build_system`, the path the lab takes with
    its own bench file: the bench names the emulators' addresses and the bus interface, and
    adds what `task` asks (by default, traditional teleoperation): C-IAC on the task's numbers
    with the endoscope when the scenario has it (fed by `Rig.frames`), a recogniser.
    Traditional teleoperation reads no marker, so its controller gets no camera: a marker
    tracker there took 38 % of a traditional suture run's time and changed no command (the
    endoscope still draws its frames for a recording: `LockstepCamera`).
    Marker tracking and the forward pass run in worker threads whose results count at their
    arrival time (`controller.workers.LOCKSTEP`): bit for bit what inline processing gives.
    The world steps on a thread of its own while the controller runs, except in a job pool's
    worker (`_step_thread_spin`): the same commands to the same world, so the same results.
    """
    clock = SimulatedClock()
    scene = scenario.scene
    emulated, device_buses, impaired, servers = {}, [], [], {}
    masters, psms = {}, {}
    run_id = next(_channel_ids)
    feeds_camera = task.ciac and scenario.endoscope.enabled  # only C-IAC reads the markers
    with ExitStack() as opened:  # closed in reverse: the controller, the servers and buses, the world
        world = PsmWorld(scene, step_thread_spin=_step_thread_spin(feeds_camera))
        opened.callback(world.close)
        for arm, (side, name) in PAIRS.items():
            channel = f"ciac-run{run_id}-psm{arm}"
            device_bus = can.Bus(interface=bus_interface, channel=channel, fd=True)
            opened.callback(device_bus.shutdown)
            device_buses.append(device_bus)
            stretch = CableStretch(CableStretchConfig(seed=seed * 10 + arm))
            emulated[arm] = EmulatedPsm(world, arm, device_bus, cable_stretch=stretch)
            emulated[arm].reset_joints(start_joints[arm], jaw=0.3)
            server = EmulatedSigma7Server(impairment=scenario.links.sigma7, seed=seed * 10 + arm)
            host, port = server.start()
            opened.callback(server.close)
            servers[arm] = server
            masters[side] = Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port,
                                            watchdog=scenario.controller.watchdog)
            psms[name] = PsmCanConfig(backend="psm-can", bus=CanBusConfig(interface=bus_interface, channel=channel,
                                                                          fd=True),
                                      T_camera_psm=in_camera(scenario, scene.T_world_psm(arm)))
        devices = BenchConfig(name=scenario.name, masters=masters, psms=psms, teleop=TeleopSettings(
            scale=scenario.controller.scale, heartbeat_timeout=scenario.controller.heartbeat_timeout))
        # the task and camera sections only with C-IAC: nothing else in the controller reads them
        bench = scenario_bench(scenario, devices, task.numbers if task.ciac else None, task.ciac, task.model,
                               with_camera=feeds_camera)
        frames = DelayedFrames(scenario.endoscope.latency, seed=seed) if bench.camera is not None else None

        def wrap_bus(arm: int, bus: can.BusABC) -> can.BusABC:
            if scenario.links.bus == LinkImpairment(delay=0.0):
                return bus
            impaired.append(ImpairedBus(bus, clock, tx=scenario.links.bus, rx=scenario.links.bus,
                                        seed=seed * 10 + arm))
            return impaired[-1]

        try:
            controller = build_system(bench, clock, opened, wrap_bus, frame_source=frames, surgemes=task.surgemes,
                                      vision=LOCKSTEP, recognition=LOCKSTEP)
        except BenchError as error:  # what the scenario and the task ask cannot be built (a model that does not fit)
            raise BadInput(f"scenario {scenario.name}: {error}") from None
        for server in servers.values():
            server.accept()
        resources = opened.pop_all()
    clients = {arm: link.master for arm, link in controller.links.items()}
    psm_clients = {arm: link.psm for arm, link in controller.links.items()}
    return Rig(clock, world, emulated, servers, clients, psm_clients, device_buses, controller, resources, bench,
               frames, impaired)
