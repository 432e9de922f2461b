"""The harness's one tick loop: simulated time, every link on its real transport, a recording.

Each tick the clock advances, the display delay line hands the operator what the display
shows, the task turns that into hands, the endoscope renders when a frame is due, the
hooks act, the rig publishes, servos and runs the controller (`Rig.tick`), and the joint
commands and events are recorded; then the task keeps its metrics and records its own
topics at the record rate. Nothing reads the wall clock except the real-time figure,
which is reported, never used. Same scenario, task and seed: same command digest.
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import TypeVar

from harness.emulators.latency import DelayLine, LinkImpairment
from harness.foxglove_channels import RunChannels
from harness.lockstep.camera_link import LockstepCamera
from harness.lockstep.events import EventLog, run_events
from harness.lockstep.records import record_commands
from harness.lockstep.rig import TickProfile, build_rig
from harness.lockstep.settings import ScenarioBase
from harness.lockstep.task import Episode, Task, TickHook
from harness.recording import RECORDING, Mirror, Recorder

V = TypeVar("V")
R = TypeVar("R")


def run_episode(scenario: ScenarioBase, task: Task[V, R], seed: int, hooks: Sequence[TickHook] = (),
                out_dir: Path | None = None, record_images: float = 10.0, live: Mirror | None = None,
                profile: bool = False, camera_process: bool = True) -> R:
    """Run `task` until it is done or the scenario's time limit; returns `task.result(...)`.

    `hooks` act around every tick (fault injection); with `out_dir` an MCAP recording
    `run.mcap` is written there with endoscope images at `record_images` Hz (0: none), its
    `/events` as they happen, and every message also goes to `live` (a viewer) when given;
    `profile` times the parts of every tick (`Rig.profile`); `camera_process` draws the
    endoscope's frames and tracks their markers in a worker process (the same results as
    inline: `harness.lockstep.camera_process`)."""
    rig = build_rig(scenario, seed, task.start_joints(), task=task.bench())
    recorder = Recorder(out_dir / RECORDING, live=live) if out_dir is not None else None
    log = EventLog(rig, recorder) if recorder is not None else None
    try:
        channels = (RunChannels(recorder, scenario.scene, rig, scenario.endoscope.camera, record_images)
                    if recorder is not None else None)
        rig.profile = TickProfile() if profile else None
        occluders = task.reset(rig)
        # the endoscope draws for the controller's feed (C-IAC) and for a recording, else not at all
        camera = (LockstepCamera(scenario, rig, seed, recorder, occluders=occluders, channels=channels,
                                 process=camera_process)
                  if scenario.endoscope.enabled and (rig.frames is not None or recorder is not None) else None)
        display: DelayLine[V] = DelayLine(LinkImpairment(delay=scenario.links.display_delay), seed=seed)
        record_every = max(1, round(1.0 / (scenario.record_rate * scenario.period)))
        seen: V | None = None
        ticks = 0
        timed = rig.profile
        if timed:
            timed.cpu.start()
        wall_start = time.perf_counter()
        if log is not None:
            log.mark(rig.clock.now(), "run_start", task.describe())
            channels.start(rig.clock.now())
        while not task.done and rig.clock.now() < scenario.time_limit:
            t0 = time.perf_counter() if timed else 0.0
            now = rig.clock.advance(scenario.period)
            ticks += 1
            for shown in display.pop_due(now):
                seen = shown
            hands = task.hands(now, seen)
            t1 = time.perf_counter() if timed else 0.0
            if camera is not None:
                camera.step(now)
            t2 = time.perf_counter() if timed else 0.0
            for hook in hooks:
                hook.before_tick(now, rig, hands)
            rig.tick(now, scenario.period, hands)
            for hook in hooks:
                hook.after_tick(now, rig)
            t3 = time.perf_counter() if timed else 0.0
            if recorder is not None:
                record_commands(recorder, rig)
                log.after_tick()
            shown = task.after_tick(now, ticks, rig)
            if shown is not None:
                display.push(now, shown)
            if recorder is not None and ticks % record_every == 0:
                task.record(now, ticks, recorder, channels)
            if timed:
                t4 = time.perf_counter()
                timed.around(t2 - t1, t1 - t0 + t4 - t3, t4 - t0)
        end = rig.clock.now()
        if timed:
            timed.cpu.stop()
        events = run_events(rig)
        if log is not None:
            log.mark(end, "run_end", "operator finished" if task.done else "time limit")
    finally:
        if recorder is not None:
            recorder.close()
        rig.close()
    wall = time.perf_counter() - wall_start
    if rig.profile is not None:
        rig.profile.workers(rig.controller, camera.worker if camera is not None else None)
    return task.result(Episode(
        ticks=ticks, sim_time_s=end, wall_time_s=wall, events=events,
        command_digest=recorder.command_digest if recorder is not None else "",
        commands=recorder.commands if recorder is not None else 0,
        recording=str(out_dir / RECORDING) if out_dir is not None else None, profile=rig.profile))
