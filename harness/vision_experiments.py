"""Vision experiments: the paper's Table I, detection against occlusion, and frame costs.

- `ciac-harness vision-accuracy --poses 80 --seed 1 --json FILE`: PSM1 (pybullet) is put
  at random settled poses in view (keydot within 50 deg of facing the endoscope and wholly
  in the image; beyond 50 deg the 6 mm keydot's bits fall under 3 px and its corner error
  doubles). First `--calibration-poses` of them register the camera to PSM1
  (`controller.registration`); then, at `--poses` fresh ones, the CHENA pose from vision
  (keydot pose through the registration and the fixed mount) and from the encoders (with
  the PSM emulator's cable-stretch offsets) is compared with pybullet's ground truth.
  It prints mean and std of the absolute x, y, z (mm, PSM1 base frame) and roll, pitch,
  yaw (deg, CHENA frame) errors, as the paper's Table I. The main vision row registers
  with the true joints (a calibration whose reference is exact); a second row registers
  with the encoder joints, to show what an uncorrected cable stretch does to it.
- `ciac-harness vision-occlusion`: detection rate of board and keydot with 0/25/50/75/100 %
  of each covered (a tissue flap on the board, a cover on the keydot), next to the hidden
  fraction the renderer measured.
- `ciac-harness vision-bench`: median frame synthesis and detection times at 640 x 480
  on a 30 Hz sequence with PSM1 moving, wall and CPU time (printed, never judged).

The CLI (`harness.commands.vision`) prints and writes these figures.
"""
from __future__ import annotations

import itertools
import time

import can
import numpy as np
from scipy.spatial.transform import Rotation

from controller import kinematics, markers, registration
from controller.registration import keydot_in_psm1
from controller.vision import MarkerTracker
from firmware_io.endoscope import CameraModel
from harness.emulators.cable_stretch import CableStretch, CableStretchConfig
from harness.emulators.endoscope import (
    EmulatedEndoscope,
    EndoscopeConfig,
    RenderedFrame,
    ScenePoses,
)
from harness.emulators.endoscope_faults import (
    CoverTarget,
    EndoscopeFaults,
    FaultyEndoscope,
)
from harness.emulators.psm import EmulatedPsm, PsmWorld
from harness.lockstep.rig import aim_joints
from harness.scene import PARKED_TIPS, Scene

PAPER_MEAN = (0.652, 0.933, 0.843, 2.510, 2.299, 1.238)
PAPER_STD = (0.997, 0.873, 0.676, 2.727, 1.828, 1.375)
AXES = ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")
#: where PSM1's tip is drawn from (world frame, m): over the phantom, in the camera's view
TIP_BOX = (np.array([0.0, -0.045, 0.005]), np.array([0.08, 0.0, 0.04]))
MAX_TILT_DEG = 50.0
_channels = itertools.count()


def view_joints(rng: np.random.Generator, scene: Scene, max_tilt_deg: float = MAX_TILT_DEG) -> np.ndarray:
    """Random PSM1 joints with the tip in TIP_BOX, the wrist and roll random, and the keydot
    within `max_tilt_deg` of facing the endoscope (it may still be hidden or cut off)."""
    T_psm1_world = np.linalg.inv(scene.T_world_psm(1))
    T_camera_psm1 = scene.T_camera_psm(1)
    while True:
        q = aim_joints((T_psm1_world @ np.append(rng.uniform(*TIP_BOX), 1.0))[:3])
        q[3] = rng.uniform(-np.pi, np.pi)
        q[4:6] = rng.uniform(-0.8, 0.8, 2)
        try:
            kinematics.check_limits(q)
        except kinematics.KinematicsError:
            continue
        T = T_camera_psm1 @ keydot_in_psm1(q)
        if -float(T[:3, 2] @ T[:3, 3]) / float(np.linalg.norm(T[:3, 3])) >= np.cos(np.radians(max_tilt_deg)):
            return q


def park_joints(scene: Scene) -> np.ndarray:
    """PSM2's joints with its tip parked where the runner parks it (in view, clear of PSM1)."""
    return aim_joints((np.linalg.inv(scene.T_world_psm(2)) @ np.append(PARKED_TIPS[2], 1.0))[:3])


class _Bed:
    """The pybullet PSM world, an endoscope and a tracker: one settled pose at a time."""

    def __init__(self, seed: int, config: EndoscopeConfig | None = None) -> None:
        self.scene = Scene()
        self.world = PsmWorld(self.scene, gravity=False)
        self.buses = [can.Bus(interface="virtual", channel=f"vision-{next(_channels)}") for _ in range(2)]
        stretch = CableStretch(CableStretchConfig(seed=seed))
        self.psms = {arm: EmulatedPsm(self.world, arm, bus, cable_stretch=stretch if arm == 1 else None)
                     for arm, bus in zip((1, 2), self.buses)}
        self.psms[2].reset_joints(park_joints(self.scene), 0.3)
        self.camera = CameraModel()
        self.endoscope = EmulatedEndoscope(self.camera, self.scene.T_world_camera, config or EndoscopeConfig(seed=seed))
        self.T_camera_world = np.linalg.inv(self.scene.T_world_camera)
        self.T_psm1_world = np.linalg.inv(self.scene.T_world_psm(1))
        self.rng = np.random.default_rng(seed)

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()
        self.world.close()

    def poses(self) -> ScenePoses:
        return ScenePoses.of_tools(self.scene, self.psms[1].tool_pose_world(), self.psms[2].tool_pose_world())

    def random_joints(self) -> np.ndarray:
        return view_joints(self.rng, self.scene)

    def settle(self, q: np.ndarray, now: float) -> RenderedFrame:
        """Put PSM1 at rest at `q` and capture the frame at `now`."""
        self.psms[1].reset_joints(q, 0.3)
        return self.endoscope.capture(now, self.poses())


def _errors(T_true: np.ndarray, T_est: np.ndarray) -> np.ndarray:
    """x, y, z (mm) and roll, pitch, yaw (deg, of R_true^T R_est) errors."""
    angles = Rotation.from_matrix(T_true[:3, :3].T @ T_est[:3, :3]).as_euler("xyz", degrees=True)
    return np.concatenate([(T_est[:3, 3] - T_true[:3, 3]) * 1e3, angles])


def _row(errors: list[np.ndarray]) -> dict:
    a = np.abs(np.asarray(errors))
    return {"mean": dict(zip(AXES, a.mean(axis=0).tolist())), "std": dict(zip(AXES, a.std(axis=0).tolist())), "n": len(a)}


def accuracy(poses: int, seed: int, calibration_poses: int) -> dict:
    """The CHENA pose errors of vision and kinematics at `poses` random settled poses (Table I)."""
    bed = _Bed(seed)
    tracker = MarkerTracker(bed.camera)
    T_chena_keydot_inv = np.linalg.inv(markers.T_CHENA_KEYDOT)
    clock = itertools.count(start=10.0, step=1.0)  # settled poses a second apart: no tracking carried over
    misses = 0

    def observe(count: int, T_camera_psm1: np.ndarray | None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """`count` (T_camera_keydot, T_psm1_tool true, encoder joints) at random poses in
        view; with a registration, the encoders' keydot pose through it is the prior that
        picks between the two poses a small marker admits."""
        nonlocal misses
        out = []
        while len(out) < count:
            rendered = bed.settle(bed.random_joints(), next(clock))
            if rendered.truth.keydot_hidden > 0.0:
                continue  # not wholly in view: not one of the "poses in view"
            q_true = bed.psms[1].true_joint_positions()
            q_meas = np.asarray(bed.psms[1].cable_stretch.measured(q_true))
            prior = None if T_camera_psm1 is None else T_camera_psm1 @ keydot_in_psm1(q_meas[:6])
            result = tracker.process(rendered.frame, now=rendered.frame.timestamp, keydot_prior=prior)
            if not result.keydot_seen:
                misses += 1
                if misses > count:
                    raise RuntimeError(f"keydot missed in {misses} frames where it was wholly in view")
                continue
            out.append((result.T_camera_keydot, bed.T_psm1_world @ bed.psms[1].tool_pose_world(), q_meas[:6]))
        return out

    try:
        calibration = observe(calibration_poses, None)
        cam = [c[0] for c in calibration]
        psm_true = [c[1] @ markers.T_TOOL1_KEYDOT for c in calibration]  # pybullet's tool pose, exact
        reg_true = registration.register(cam, psm_true)
        reg_meas = registration.register(cam, [keydot_in_psm1(c[2]) for c in calibration])
        T_camera_psm1 = bed.T_camera_world @ bed.scene.T_world_psm(1)
        rows: dict[str, list[np.ndarray]] = {"vision": [], "kinematics": [], "vision_encoder_registration": []}
        for T_camera_keydot, T_psm1_tool, q_meas in observe(poses, reg_meas.T_camera_psm):
            truth = T_psm1_tool @ markers.T_TOOL1_CHENA
            for name, reg in (("vision", reg_true), ("vision_encoder_registration", reg_meas)):
                est = np.linalg.inv(reg.T_camera_psm) @ T_camera_keydot @ T_chena_keydot_inv
                rows[name].append(_errors(truth, est))
            rows["kinematics"].append(_errors(truth, kinematics.forward(q_meas) @ markers.T_TOOL1_CHENA))
    finally:
        bed.close()
    report = {name: _row(errs) for name, errs in rows.items()}
    registrations = {}
    for name, reg in (("true_joints", reg_true), ("encoder_joints", reg_meas)):
        e = _errors(T_camera_psm1, reg.T_camera_psm)
        registrations[name] = {"residual_rms_mm": reg.position_rms * 1e3, "residual_rms_deg": float(np.degrees(reg.rotation_rms)),
                               "residual_median_mm": float(np.median(reg.position_residuals) * 1e3),
                               "residual_median_deg": float(np.degrees(np.median(reg.rotation_residuals))),
                               "error_mm": float(np.linalg.norm(e[:3])), "error_deg": float(np.linalg.norm(e[3:]))}
    vision, kin = report["vision"]["mean"], report["kinematics"]["mean"]
    return {
        "poses": poses, "seed": seed, "calibration_poses": calibration_poses, "keydot_missed_in_view": misses,
        "paper": {"mean": dict(zip(AXES, PAPER_MEAN)), "std": dict(zip(AXES, PAPER_STD))},
        **report, "registration": registrations,
        "acceptance": {
            "vision_position_below_0.5mm": all(vision[a] < 0.5 for a in AXES[:3]),
            "vision_orientation_below_1deg": all(vision[a] < 1.0 for a in AXES[3:]),
            "kinematics_worse_than_vision_position": float(np.mean([kin[a] for a in AXES[:3]])) > float(np.mean([vision[a] for a in AXES[:3]])),
        },
    }


def occlusion(frames: int, seed: int, fractions: list[float]) -> dict:
    """Board and keydot detection rates at each covered fraction, beside the hidden fraction rendered."""
    bed = _Bed(seed)
    tracker = MarkerTracker(bed.camera)
    levels = []
    try:
        for level, fraction in enumerate(fractions):
            faulty = FaultyEndoscope(bed.endoscope, EndoscopeFaults(occluders=[CoverTarget(target="board", fraction=fraction),
                                                                              CoverTarget(target="keydot", fraction=fraction)]))
            seen, hidden = [], []
            for k in range(frames):
                bed.psms[1].reset_joints(bed.random_joints(), 0.3)
                rendered = faulty.capture(1000.0 * level + k, bed.poses())
                result = tracker.process(rendered.frame, now=rendered.frame.timestamp)
                seen.append((result.board_seen, result.keydot_seen))
                hidden.append((rendered.truth.board_hidden, rendered.truth.keydot_hidden))
            s, h = np.asarray(seen, float), np.asarray(hidden)
            whole = h >= 1.0 - 1e-9
            levels.append({"covered": fraction, "board_detected": s[:, 0].mean(), "keydot_detected": s[:, 1].mean(),
                           "board_hidden_mean": h[:, 0].mean(), "keydot_hidden_mean": h[:, 1].mean(),
                           "detected_when_wholly_hidden": int((s.astype(bool) & whole).sum()),
                           "unoccluded_frames": [int((h[:, i] == 0).sum()) for i in (0, 1)],
                           "detected_when_unoccluded": [float(s[h[:, i] == 0, i].mean()) if (h[:, i] == 0).any() else None for i in (0, 1)]})
    finally:
        bed.close()
    return {"frames_per_level": frames, "seed": seed, "levels": levels}


def frame_costs(frames: int, seed: int) -> dict:
    """Median wall and CPU ms of rendering and detecting one 640 x 480 frame, PSM1 moving at 30 Hz."""
    bed = _Bed(seed)
    tracker = MarkerTracker(bed.camera)
    q0 = bed.random_joints()
    walls, cpus = {"render": [], "detect": []}, {"render": [], "detect": []}
    seen = []
    try:
        for k in range(frames):
            q = q0 + np.array([0.05, 0.05, 0.005, 0.2, 0.1, 0.1]) * np.sin(2 * np.pi * k / 90.0 + np.arange(6))
            bed.psms[1].reset_joints(q, 0.3)
            poses, now = bed.poses(), k / 30.0
            w, c = time.perf_counter(), time.thread_time()
            rendered = bed.endoscope.capture(now, poses)
            walls["render"].append(time.perf_counter() - w)
            cpus["render"].append(time.thread_time() - c)
            w, c = time.perf_counter(), time.thread_time()
            result = tracker.process(rendered.frame, now=now)
            walls["detect"].append(time.perf_counter() - w)
            cpus["detect"].append(time.thread_time() - c)
            seen.append((result.board_seen, result.keydot_seen))
    finally:
        bed.close()
    med = lambda v: float(np.median(v) * 1e3)  # noqa: E731
    out = {"frames": frames, "resolution": [bed.camera.width, bed.camera.height],
           **{f"{part}_median_ms": med(walls[part]) for part in walls}, **{f"{part}_cpu_median_ms": med(cpus[part]) for part in cpus},
           "board_seen": float(np.mean([s[0] for s in seen])), "keydot_seen": float(np.mean([s[1] for s in seen]))}
    out["camera_ms_per_simulated_s_at_30Hz"] = 30.0 * (out["render_median_ms"] + out["detect_median_ms"])
    return out
