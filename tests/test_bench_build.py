"""`build_controller` on a bench that points at lock-step emulators, as the rig wires them."""
import itertools
from dataclasses import replace
import socket
from contextlib import ExitStack

import can
import numpy as np
import pytest

from controller.assembly import build_controller
from controller.bench import BenchConfig, CanBusConfig, PsmCanConfig, Sigma7TcpMaster
from controller.device_registry import DeviceOpenError
from controller import kinematics
from controller.alignment import aligned_master_rotation
from controller.safety import SupervisorState
from controller.teleop import R_CAMERA_MASTER
from firmware_io.clock import SimulatedClock
from harness.emulators.cable_stretch import CableStretch, CableStretchConfig
from harness.emulators.can_link import ImpairedBus
from harness.emulators.latency import LinkImpairment
from harness.emulators.psm import EmulatedPsm, PsmWorld
from harness.emulators.sigma7 import EmulatedSigma7Server, settle, settle_forces
from harness.lockstep.rig import aim_joints, hand_state
from harness.scene import PARKED_TIPS, Scene

PERIOD = 0.001
_ids = itertools.count()
#: PSM bases turned about the vertical, so that R_camera_psm is not symmetric: a transposed
#: rotation anywhere between the bench and the mapping sends the tool the wrong way
TURNED = Scene(psm1_rpy=(0.0, 0.0, 0.6), psm2_rpy=(0.0, 0.0, -0.4))


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LockStep:
    """Both PSMs in pybullet on virtual buses, both sigma.7 servers on loopback, a bench naming
    them, and the controller `build_controller` makes of it; `run` ticks all of it at 1 kHz."""

    def __init__(self, scene=Scene(), wrap=None, seed=1):
        self.clock, self.scene = SimulatedClock(), scene
        self.world = PsmWorld(scene)
        self.stack = ExitStack()
        self.psms, self.servers, self.impaired, joints = {}, {}, [], {}
        masters, psms = {}, {}
        run = next(_ids)
        for arm, side, name in ((1, "right", "psm1"), (2, "left", "psm2")):
            channel = f"bench-build{run}-{name}"
            device = can.Bus(interface="virtual", channel=channel, fd=True)
            self.stack.callback(device.shutdown)
            psm = EmulatedPsm(self.world, arm, device, cable_stretch=CableStretch(CableStretchConfig(seed=seed + arm)))
            tip = np.linalg.inv(scene.T_world_psm(arm)) @ np.append(PARKED_TIPS[arm], 1.0)
            joints[arm] = aim_joints(tip[:3])
            psm.reset_joints(joints[arm], jaw=0.3)
            self.psms[arm] = psm
            server = EmulatedSigma7Server(impairment=LinkImpairment(delay=0.0), seed=arm)
            host, port = server.start()
            self.stack.callback(server.close)
            self.servers[arm] = server
            masters[side] = Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port)
            psms[name] = PsmCanConfig(backend="psm-can", bus=CanBusConfig(interface="virtual", channel=channel, fd=True),
                                      R_camera_psm=scene.T_camera_psm(arm)[:3, :3].tolist())
        self.bench = BenchConfig(masters=masters, psms=psms)

        def wrap_bus(arm, bus):
            self.impaired.append(ImpairedBus(bus, self.clock, rx=wrap, seed=arm))
            return self.impaired[-1]

        self.controller = build_controller(self.bench, self.clock, self.stack, wrap_bus if wrap else None)
        for server in self.servers.values():
            server.accept()
        self.hands = {1: np.zeros(3), 2: np.zeros(3)}
        # the operator holds each master aligned with its tool, so that teleoperation engages
        self.turned = {arm: aligned_master_rotation(link.mapping.R_psm_master, kinematics.forward(joints[arm]))
                       for arm, link in self.controller.links.items()}

    def run(self, seconds, velocity=np.zeros(3)):
        """Tick for `seconds`; the right hand moves at `velocity` (master frame, m/s)."""
        links = self.controller.links
        for _ in range(round(seconds / PERIOD)):
            now = self.clock.advance(PERIOD)
            self.hands[1] = self.hands[1] + velocity * PERIOD
            for arm, server in self.servers.items():
                hand = hand_state(self.hands[arm], velocity if arm == 1 else np.zeros(3))
                server.publish(now, replace(hand, rotation=self.turned[arm]))
                server.pump(now)
                settle(links[arm].master, server)
            for bus in self.impaired:
                bus.pump(now)
            for psm in self.psms.values():
                psm.update(now, PERIOD)
            self.world.step()
            for bus in self.impaired:
                bus.pump(now)
            self.controller.update(now, PERIOD)
            for arm, server in self.servers.items():
                settle_forces(links[arm].master, server)

    def tips(self):
        return {arm: psm.tool_pose_world()[:3, 3].copy() for arm, psm in self.psms.items()}

    def close(self):
        self.stack.close()
        self.world.close()


def test_the_built_controller_enables_both_arms_and_holds_them():
    bed = LockStep()
    try:
        start = bed.tips()
        bed.run(0.6)
        for arm, link in bed.controller.links.items():
            assert link.supervisor.state is SupervisorState.ENABLED
            assert link.psm.robot_state == "ENABLED" and link.command is not None
            assert [e.kind for e in link.supervisor.events] == ["arm_enabled", "homed", "engaged"]
            assert link.master.decoder.accepted >= 590
        assert bed.controller.events == []
        for arm, tip in bed.tips().items():
            assert np.linalg.norm(tip - start[arm]) < 2e-4, arm  # a still hand holds the tool still
    finally:
        bed.close()


def test_master_motion_reaches_the_tool_through_the_bench_rotations():
    bed = LockStep(TURNED)
    try:
        bed.run(0.3)
        before = bed.tips()
        bed.run(0.25, velocity=np.array([0.04, 0.0, 0.0]))  # 10 mm along the master's x
        bed.run(0.5)
        after = bed.tips()
        R_world_master = TURNED.T_world_camera[:3, :3] @ R_CAMERA_MASTER
        expected = 0.3 * R_world_master @ np.array([0.01, 0.0, 0.0])
        moved = after[1] - before[1]
        assert np.linalg.norm(moved - expected) < 3e-4, (moved, expected)
        assert np.linalg.norm(after[2] - before[2]) < 2e-4
        assert bed.controller.state(1) is SupervisorState.ENABLED
    finally:
        bed.close()


def test_wrap_bus_puts_the_harness_shim_between_client_and_bus():
    bed = LockStep(wrap=LinkImpairment(delay=0.0, loss=1.0))  # nothing the PSMs send gets through
    try:
        bed.run(0.3)
        assert len(bed.impaired) == 2
        for link in bed.controller.links.values():
            assert link.supervisor.state is SupervisorState.DISABLED and link.psm.robot_state is None
    finally:
        bed.close()


def test_a_device_that_does_not_open_is_named_and_the_opened_ones_are_closed():
    right = EmulatedSigma7Server()
    host, port = right.start()
    dead = _free_port()
    channel = f"bench-build{next(_ids)}"
    bus = {"interface": "virtual", "channel": channel}
    bench = BenchConfig(
        masters={"right": Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port),
                 "left": Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=dead, connect_timeout=0.5)},
        psms={name: PsmCanConfig(backend="psm-can", bus=bus, R_camera_psm=np.eye(3).tolist()) for name in ("psm1", "psm2")},
    )
    try:
        with pytest.raises(DeviceOpenError, match=f"left master \\(sigma7-tcp {host}:{dead}\\): ConnectionRefusedError"):
            build_controller(bench, SimulatedClock())
        right.accept()  # the right master's connection was made, then closed on the way out
        right.pump(0.0)
        assert not right.client_connected
    finally:
        right.close()


def test_a_socketcand_bus_with_nobody_listening_fails_at_once_with_its_address():
    right = EmulatedSigma7Server()
    host, port = right.start()
    dead = _free_port()
    bench = BenchConfig(
        masters={"right": Sigma7TcpMaster(backend="sigma7-tcp", host=host, port=port)},
        psms={"psm1": PsmCanConfig(backend="psm-can", R_camera_psm=np.eye(3).tolist(),
                                   bus={"interface": "socketcand", "host": "127.0.0.1", "port": dead, "channel": "psm1"})},
    )
    try:
        with pytest.raises(DeviceOpenError, match=f"psm1 \\(psm-can socketcand 127.0.0.1:{dead} channel psm1\\): "
                                                  "ConnectionRefusedError"):
            build_controller(bench, SimulatedClock())
    finally:
        right.close()
