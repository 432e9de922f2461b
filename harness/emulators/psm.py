"""Both PSMs in one pybullet world, each behind its own joint bus, speaking psm.dbc.

`PsmWorld` owns a DIRECT pybullet client (1 ms step) holding both arms at their
`Scene` bases. `EmulatedPsm` is one arm's firmware: every `update(now, period)` it
reads the controller's frames, supervises, servoes the joints with pybullet position
control and publishes STATE (every update, i.e. 1 kHz) and HEARTBEAT (100 Hz). The
runner calls `update` for both arms, then `world.step()` once.

Arm states (what HEARTBEAT reports) and their transitions:

| from      | event                                                   | to       |
|-----------|---------------------------------------------------------|----------|
| BOOT      | `boot_time` elapsed                                     | DISABLED |
| DISABLED  | ENABLE                                                  | ENABLED  |
| ENABLED   | DISABLE                                                 | DISABLED |
| ENABLED   | tracking error beyond TRACKING_TOLERANCE (6 arm joints) | FAULT    |
| ENABLED   | no setpoint for `watchdog` s (from ENABLE on)           | FAULT    |
| ENABLED   | setpoint out of limits / undecodable                    | FAULT    |
| any       | ESTOP                                                   | FAULT    |
| FAULT     | DISABLE (then ENABLE from DISABLED): nothing else       | DISABLED |
| any       | `reboot(now)` (fault injection: power cycle)            | BOOT     |

The firmware servoes on its encoders: STATE carries encoder values (`cable_stretch`
applied to the true joints) and the true joints are driven to where the encoders read
the setpoint. Entering FAULT sends one FAULT frame (code, joint, value). Outside ENABLED
the motors hold the position the arm truly had when it left ENABLED (brakes) and
setpoints are ignored. On ENABLE the setpoint becomes the current encoder reading, so
enabling never moves the arm.
A replayed ENABLE is refused: its sequence must be newer than the last command's;
DISABLE and ESTOP are always obeyed.
"""
from __future__ import annotations

import tempfile
from collections import Counter
from collections.abc import Sequence
from operator import add
from pathlib import Path

import can
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from firmware_io.bus_drain import drain
from firmware_io.psm_codec import BUS_JOINTS, CommandFrame, PsmCodec, SetpointFrame
from firmware_io.psm_limits import limit_violation, tracking_violation
from harness.emulators.cable_stretch import CableStretch
from harness.emulators.psm_urdf import EFFORT, TOOL_TIP_LINK, psm_urdf
from harness.emulators import _physics_step
from harness.emulators.pybullet_quiet import p
from harness.scene import Scene

#: s a world's step thread may poll for the next step before it sleeps, where nothing else
#: wants its core: a lock-step tick is 0.2-0.4 ms, and waking a sleeping thread on a virtual
#: CPU costs tens of µs (the servo cycles and the wait for the step 73 -> 57 µs a tick)
IDLE_SPIN = 0.0005
ARMS = (1, 2)  # the world's arms: PSM1, PSM2


def motor_gains(position_gain: float = 0.1, velocity_gain: float = 1.0) -> tuple[list[float], ...]:
    """The firmware's position control of the 7 bus joints, as `PsmWorld.command_positions`
    takes it: position gains, velocity gains, effort limits."""
    return [position_gain] * 7, [velocity_gain] * 7, list(EFFORT)


_BAD_SETPOINT_REASONS = frozenset({"non_finite", "bad_length", "decode_error"})


class PsmWorld:
    """One pybullet DIRECT client with both arms fixed at `scene.T_world_psm(arm)`.

    The world steps and then reads each arm's joint states and tool-tip frame in C
    (`harness.emulators._physics_step.Stepper`): `joint_states` and `tool_tip` hand out those
    numbers, pybullet's own, without a call into pybullet. With `step_thread_spin` (s, see
    `IDLE_SPIN`) the step and its reads run on a native thread while the caller goes on
    (`start_step`, then `finish_step` before the next use of the world): the lock-step rig
    runs the controller meanwhile; between steps the thread polls that long for the next one
    before it sleeps. Without it `start_step` steps at once. Whatever changes the world's
    state between steps goes through the world (`reset_joints`), which reads it again.
    """

    def __init__(self, scene: Scene | None = None, *, gravity: bool = True, timestep: float = 0.001,
                 step_thread_spin: float | None = None) -> None:
        self.scene = scene or Scene()
        self.timestep = timestep
        self.client = p.connect(p.DIRECT)
        handle = _physics_step.take_direct_handle()
        if handle is None:
            p.disconnect(physicsClientId=self.client)
            raise RuntimeError("pybullet was imported before harness.emulators.pybullet_quiet, so the PSM world "
                               "cannot step in C: import pybullet from there")
        p.setTimeStep(timestep, physicsClientId=self.client)
        p.setGravity(0.0, 0.0, -9.81 if gravity else 0.0, physicsClientId=self.client)
        self.bodies: dict[int, int] = {}
        self.joint_indices: dict[int, list[int]] = {}
        self.tool_tip_index: dict[int, int] = {}
        self._dof_indices: dict[int, tuple[tuple[int, ...], tuple[int, ...]]] = {}
        with tempfile.TemporaryDirectory(prefix="ciac_psm_") as tmp:
            for arm in ARMS:
                path = Path(tmp) / f"psm{arm}.urdf"
                path.write_text(psm_urdf(f"psm{arm}"))
                self._load(arm, str(path))
        watch = [(self.bodies[arm], tuple(self.joint_indices[arm]), self.tool_tip_index[arm], *self._dof_indices[arm])
                 for arm in ARMS]
        self._stepper = _physics_step.Stepper(handle, watch, step_thread_spin)
        self._slot = {arm: slot for slot, arm in enumerate(ARMS)}
        self.steps_beside = step_thread_spin is not None  # whether `start_step` returns before the step is done

    def _load(self, arm: int, path: str) -> None:
        T = self.scene.T_world_psm(arm)
        quat = _matrix_to_quaternion(T[:3, :3])
        body = p.loadURDF(path, T[:3, 3].tolist(), quat, useFixedBase=True,
                          flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.client)
        names, infos = {}, {}
        for j in range(p.getNumJoints(body, physicsClientId=self.client)):
            info = infos[j] = p.getJointInfo(body, j, physicsClientId=self.client)
            names[info[1].decode()] = j
            if info[12].decode() == TOOL_TIP_LINK:
                self.tool_tip_index[arm] = j
        for link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
            # no link has a collision shape; leaving them out of the broadphase as well saves
            # about a third of every step
            p.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=self.client)
        self.bodies[arm] = body
        self.joint_indices[arm] = [names[n] for n in BUS_JOINTS]
        self._dof_indices[arm] = tuple(tuple(infos[j][k] for j in self.joint_indices[arm]) for k in (3, 4))  # q, u

    def joint_states(self, arm: int) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """The arm's 7 bus joints now: positions, velocities and applied motor torques."""
        return self._stepper.joints(self._slot[arm])

    def tool_tip(self, arm: int) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """The arm's tool-tip link frame in the world now: position and quaternion (x, y, z, w)."""
        return self._stepper.link(self._slot[arm])

    def command_positions(self, arm: int, targets: Sequence[float], position_gains: Sequence[float],
                          velocity_gains: Sequence[float], forces: Sequence[float]) -> None:
        """Position control of the arm's bus joints from the next step on (what pybullet's
        setJointMotorControlArray with POSITION_CONTROL does, submitted just before the step)."""
        self._stepper.command(self._slot[arm], targets, position_gains, velocity_gains, forces)

    def reset_joints(self, arm: int, values: Sequence[float]) -> None:
        """Teleport the arm's bus joints to `values` at rest."""
        for index, value in zip(self.joint_indices[arm], values):
            p.resetJointState(self.bodies[arm], index, value, 0.0, physicsClientId=self.client)
        self._stepper.refresh()

    def step(self) -> None:
        """One step, at once."""
        self.start_step()
        self.finish_step()

    def start_step(self) -> None:
        """Step, on the world's thread if it has one: nothing may use the world until `finish_step`."""
        self._stepper.start()

    def finish_step(self) -> None:
        """Wait for the step `start_step` began (at once if it stepped inline); if the thread
        has not woken for it yet, step here instead (`stolen_steps`): the same step either way."""
        self._stepper.finish()

    @property
    def stolen_steps(self) -> int:
        """Steps `finish_step` took itself because the world's thread had not woken for them."""
        return self._stepper.stolen

    def close(self) -> None:
        self._stepper.close()
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> PsmWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _matrix_to_quaternion(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat().tolist()  # x, y, z, w as pybullet wants


class PsmFaultKnobs(BaseModel):
    """Fault injection, all off by default; a scenario may flip them while running."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    drop_feedback: bool = Field(False, description="stop publishing STATE (heartbeats continue)")
    following_offset: tuple[float, ...] = Field(
        (0.0,) * 7, min_length=7, max_length=7,
        description="constant offset added to the servo target per bus joint (rad; m for insertion)",
    )
    stop_heartbeat: bool = Field(False, description="stop publishing HEARTBEAT (STATE continues)")


class EmulatedPsm:
    """One arm's firmware on `bus`: servo loop, supervision, STATE and HEARTBEAT."""

    def __init__(
        self,
        world: PsmWorld,
        arm: int,
        bus: can.BusABC,
        *,
        faults: PsmFaultKnobs | None = None,
        cable_stretch: CableStretch | None = None,
        watchdog: float = 0.030,
        heartbeat_period: float = 0.010,
        boot_time: float = 0.020,
        position_gain: float = 0.1,
        velocity_gain: float = 1.0,
    ) -> None:
        self.world, self.arm, self._bus = world, arm, bus
        self._codec = PsmCodec(arm)
        self._state_message = self._codec.state_message
        self._decode = self._codec.decode
        self.faults = faults or PsmFaultKnobs()
        self.cable_stretch = cable_stretch or CableStretch()
        self.watchdog, self.boot_time = watchdog, boot_time
        self._heartbeat_ns = round(heartbeat_period * 1e9)
        self._gains = motor_gains(position_gain, velocity_gain)
        self.rejected: Counter[str] = Counter()
        self.bus_errors = 0
        self.state = "BOOT"
        self.fault_code: str | None = None
        self._boot_start: float | None = None
        self._state_seq = self._heartbeat_counter = 0
        self._next_heartbeat_ns: int | None = None
        self._command_seq: int | None = None
        self._setpoint_seq: int | None = None
        true = self.true_joint_positions().tolist()
        self._load: tuple[float, ...] = (0.0,) * 7
        self._measured: list[float] = self.cable_stretch.measured(true)
        self._setpoint: Sequence[float] = list(self._measured)  # 7 encoder values, as the last SETPOINT said
        self._setpoint_time = 0.0
        self._hold: list[float] = true
        self._sent_target: list[float] | None = None

    # --- ground truth ---------------------------------------------------------------
    def true_joint_positions(self) -> np.ndarray:
        """True joint values (7: six joints, then the jaw), not what the encoders say."""
        return np.array(self.world.joint_states(self.arm)[0])

    def tool_pose_world(self) -> np.ndarray:
        """True 4x4 pose of the tool-tip link in the world frame, from pybullet."""
        pos, quat = self.world.tool_tip(self.arm)
        r = p.getMatrixFromQuaternion(quat)  # row-major 3x3
        return np.array(((r[0], r[1], r[2], pos[0]), (r[3], r[4], r[5], pos[1]), (r[6], r[7], r[8], pos[2]),
                         (0.0, 0.0, 0.0, 1.0)))

    def reset_joints(self, q: np.ndarray, jaw: float) -> None:
        """Teleport the arm to `q` (6) and `jaw` at rest (scenario set-up, before enabling)."""
        values = [*np.asarray(q, dtype=float).tolist(), float(jaw)]
        if len(values) != 7:
            raise ValueError(f"PSM{self.arm} reset_joints needs 6 joint values, got {len(values) - 1}")
        problem = limit_violation(values, values[6])
        if problem is not None:
            raise ValueError(f"PSM{self.arm} reset_joints: {problem[1]}")
        self.world.reset_joints(self.arm, values)
        self._hold = list(values)
        self._measured = self.cable_stretch.measured(values)
        self._setpoint = list(self._measured)

    def reboot(self, now: float) -> None:
        """Fault injection: a power cycle. BOOT now, DISABLED after `boot_time`; counters restart."""
        self._leave_enabled()
        self.state, self.fault_code, self._boot_start = "BOOT", None, now
        self._state_seq = self._heartbeat_counter = 0
        self._command_seq = self._setpoint_seq = self._next_heartbeat_ns = None

    # --- the servo loop -------------------------------------------------------------
    def update(self, now: float, period: float) -> None:
        """One servo cycle at time `now` (s); `period` is the nominal cycle, kept for the interface."""
        if self._boot_start is None:
            self._boot_start = now
        if self.state == "BOOT" and now - self._boot_start >= self.boot_time:
            self.state = "DISABLED"
        true, velocity, self._load = self.world.joint_states(self.arm)
        self._measured = self.cable_stretch.measured(true, self._load)
        drain(self._bus, self._decode, self._on_frame, now, self)
        if self.state == "ENABLED":
            self._supervise(now)
        now_ns = round(now * 1e9)
        if self._next_heartbeat_ns is None or now_ns >= self._next_heartbeat_ns:
            self._heartbeat(now_ns)  # first, so a BOOT heartbeat precedes renumbered STATEs
        if not self.faults.drop_feedback:
            self._state_seq = (self._state_seq + 1) & 0xFFFF
            self._send(self._state_message(self._state_seq, self._measured, velocity))
        self._command_motors()

    def _on_frame(self, msg: can.Message, frame: object, now: float) -> None:
        cls = frame.__class__
        if cls is SetpointFrame:  # the 1 kHz frame first
            self._on_setpoint(frame, now)
        elif cls is str:
            self.rejected[frame] += 1
            if msg.arbitration_id == self._codec.setpoint_id and frame in _BAD_SETPOINT_REASONS:
                if self.state == "ENABLED":
                    self._fault("BAD_SETPOINT")
        elif cls is CommandFrame:
            self._on_command(frame, now)
        else:  # STATE, HEARTBEAT or FAULT of this arm from another node
            self.rejected["unexpected_frame"] += 1

    def _on_command(self, frame: CommandFrame, now: float) -> None:
        if self.state == "BOOT":
            self.rejected["command_during_boot"] += 1
            return
        if frame.command == "ENABLE":
            if self._command_seq is not None and not 0 < (frame.sequence - self._command_seq) % 65536 < 32768:
                self.rejected["stale_sequence"] += 1
                return
            self._command_seq = frame.sequence
            if self.state != "DISABLED":
                self.rejected["enable_refused"] += 1  # FAULT is left only by DISABLE first
                return
            self.state, self.fault_code = "ENABLED", None
            self._setpoint = list(self._measured)  # servo to where the encoders are: no jump
            self._setpoint_time, self._setpoint_seq = now, None
            return
        self._command_seq = frame.sequence
        if frame.command == "ESTOP":
            self._fault("ESTOP")
        elif self.state in ("ENABLED", "FAULT"):
            self._leave_enabled()
            self.state = "DISABLED"

    def _on_setpoint(self, frame: SetpointFrame, now: float) -> None:
        if self.state != "ENABLED":
            self.rejected["setpoint_not_enabled"] += 1
            return
        if self._setpoint_seq is not None and not 0 < (frame.sequence - self._setpoint_seq) % 65536 < 32768:
            self.rejected["stale_sequence"] += 1
            return
        values = frame.position
        problem = limit_violation(values, values[6])
        if problem is not None:
            self._fault("JOINT_LIMIT", problem[0], values[problem[0]])
            return
        self._setpoint, self._setpoint_seq, self._setpoint_time = values, frame.sequence, now

    def _supervise(self, now: float) -> None:
        if now - self._setpoint_time > self.watchdog:
            self._fault("WATCHDOG", value=now - self._setpoint_time)
            return
        tracking = tracking_violation(self._setpoint, self._measured)  # the jaw may be blocked by what it grips
        if tracking is not None:
            self._fault("TRACKING_ERROR", *tracking)

    def _fault(self, code: str, joint: int | None = None, value: float | None = None) -> None:
        self._leave_enabled()
        self.state, self.fault_code = "FAULT", code
        self._send(self._codec.fault(code, joint, value))

    def _leave_enabled(self) -> None:
        if self.state == "ENABLED":
            self._hold = self.true_joint_positions().tolist()  # brakes: stay where the arm truly is

    def _command_motors(self) -> None:
        if self.state == "ENABLED":
            # The firmware servoes on its encoders: drive the true joints to where the
            # encoders read setpoint (+ the injected following offset).
            goal = list(map(add, self._setpoint, self.faults.following_offset))
            target = self.cable_stretch.true_for(goal, self._load)
        else:
            target = self._hold
        if target == self._sent_target:
            return  # pybullet keeps the last motor command: do not pay for it again
        self.world.command_positions(self.arm, target, *self._gains)
        self._sent_target = target

    def _heartbeat(self, now_ns: int) -> None:
        """Due at `now_ns` (or the first since boot): the next is one period on."""
        if self._next_heartbeat_ns is None:
            self._next_heartbeat_ns = now_ns
        self._next_heartbeat_ns += self._heartbeat_ns
        if self._next_heartbeat_ns <= now_ns:  # fell behind (large period): do not burst
            self._next_heartbeat_ns = now_ns + self._heartbeat_ns
        if not self.faults.stop_heartbeat:
            self._heartbeat_counter = (self._heartbeat_counter + 1) & 0xFF
            self._send(self._codec.heartbeat(self._heartbeat_counter, self.state))

    def _send(self, msg: can.Message) -> None:
        try:
            self._bus.send(msg, timeout=0)
        except can.CanError:
            self.rejected["send_failed"] += 1
