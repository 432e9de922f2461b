"""The endoscope drawn and tracked in a worker process gives what inline drawing and tracking
give: the same command digest, C-IAC record and truth on a short suture with everything on;
the same results, tick for tick, on feeds whose frames are tracked ahead (frozen and dropped
frames, a lossy link), tracked when read (a jittery link), and after a fault delays the
controller's feed (the child's tracker goes back and tracks what was read). A job pool's
worker keeps the camera inline."""
from __future__ import annotations

import multiprocessing
import os

import numpy as np

from controller.vision import MarkerTracker, Refusal, TrackerLimits
from harness.emulators.endoscope_faults import EndoscopeFaults, FeedFault, RandomFeedFaults
from harness.emulators.latency import LinkImpairment
from harness.faults.camera_faults import LateFrames
from harness.jobs.pool import in_pool_worker, pool_outcomes
from harness.lockstep.camera_link import endoscope_model
from harness.lockstep.camera_process import CameraWorker, can_start
from harness.lockstep.episode import run_episode
from harness.reaching.runner import ReachingRun
from harness.recording import read_messages
from harness.scenarios import load_scenario
from harness.suture.runner import run_suture
from test_bench_sections import MODEL
from test_suture_run import QUICK


class Seen:
    """A TickHook: each new vision result as (tick, capture time, sequence, reasons, poses' bytes);
    from `late_from` (s) on, the controller's feed delays frames 0.4 s (as the camera_stale fault)."""

    def __init__(self, late_from: float | None = None) -> None:
        self.late_from, self.rig, self.seen, self._latest = late_from, None, [], None

    def before_tick(self, now, rig, hands) -> None:
        self.rig = rig
        camera = rig.controller.camera
        if self.late_from is not None and now >= self.late_from and not isinstance(camera.source, LateFrames):
            camera.source = LateFrames(camera.source, rig.clock, now, 0.4)

    def after_tick(self, now, rig) -> None:
        r = rig.controller.camera.latest
        if r is not None and r is not self._latest:
            self._latest = r
            poses = tuple(None if T is None else T.tobytes() for T in (r.T_camera_task, r.T_camera_keydot))
            self.seen.append((round(now, 6), r.timestamp, r.sequence, r.board.reason, r.keydot.reason, poses))


def _reaching(tmp_path, name: str, process: bool, latency: LinkImpairment, faults: EndoscopeFaults = EndoscopeFaults(),
              late_from: float | None = None) -> tuple:
    scenario = load_scenario("target-reaching-camera")
    endoscope = scenario.endoscope.model_copy(update={"latency": latency, "faults": faults})
    scenario = scenario.model_copy(update={"time_limit": 1.5, "endoscope": endoscope})
    hook = Seen(late_from)
    result = run_episode(scenario, ReachingRun(scenario, 1, "ciac"), 1, hooks=[hook], out_dir=tmp_path / name,
                         record_images=0.0, camera_process=process)
    return result.command_digest, hook.seen, hook.rig.controller.camera.tracker


def _same(tmp_path, **kwargs) -> tuple[CameraWorker, list]:
    digest, seen, _ = _reaching(tmp_path, "inline", False, **kwargs)
    digest_p, seen_p, worker = _reaching(tmp_path, "process", True, **kwargs)
    assert isinstance(worker, CameraWorker) and len(worker.track_s) >= 20  # the child really tracked
    assert len(seen) >= 20 and seen_p == seen and digest_p == digest
    return worker, seen


def test_a_short_suture_with_everything_on_has_the_inline_digest_and_ciac_record(tmp_path):
    scenario = load_scenario("four-throw-suture").model_copy(update={"time_limit": 2.5})
    runs, hooks = {}, {}
    for process in (False, True):
        hooks[process] = Seen()
        runs[process] = run_suture(scenario, seed=3, controller="ciac", skill=QUICK, throws=1, model=MODEL,
                                   hooks=[hooks[process]], out_dir=tmp_path / str(process), record_images=5.0,
                                   camera_process=process)
    inline, process = runs[False], runs[True]
    assert process.command_digest == inline.command_digest != ""
    topics = ("/ciac/psm1", "/endoscope/truth", "/endoscope/annotations", "/surgeme")
    recorded = [read_messages(run.recording, topics) for run in (inline, process)]
    assert recorded[1] == recorded[0] and sum(m[0] == "/ciac/psm1" for m in recorded[0]) >= 100
    assert sum(m[0] == "/endoscope/truth" for m in recorded[0]) >= 70
    images = [read_messages(run.recording, ["/endoscope/image"]) for run in (inline, process)]
    assert images[1] == images[0] and len(images[0]) >= 10  # the pixels came back for the image channel
    assert hooks[True].seen == hooks[False].seen and sum(s[3] == Refusal.SEEN for s in hooks[False].seen) >= 50
    np.testing.assert_array_equal(process.timeline["lambda"], inline.timeline["lambda"])
    worker = hooks[True].rig.controller.camera.tracker
    assert isinstance(worker, CameraWorker) and worker.rewinds == 0 and len(worker.draw_s) >= 70


def test_frozen_and_dropped_frames_on_a_lossy_link_are_tracked_ahead_with_the_inline_results(tmp_path):
    faults = EndoscopeFaults(feed=[FeedFault(kind="freeze", start=0.5, end=0.9)],
                             random=RandomFeedFaults(drop_frames=0.1), seed=2)
    worker, seen = _same(tmp_path, latency=LinkImpairment(delay=0.033, loss=0.1), faults=faults)
    reasons = {s[3] for s in seen}
    assert {Refusal.SEEN, Refusal.FROZEN, Refusal.STALE} <= reasons and worker.rewinds == 0


def test_a_jittery_link_tracks_each_frame_when_read_with_the_inline_results(tmp_path):
    worker, _ = _same(tmp_path, latency=LinkImpairment(delay=0.033, jitter=0.01, reorder=0.1, reorder_hold=0.02))
    assert worker.rewinds == 0


def test_a_feed_delayed_after_the_fact_rewinds_the_child_once_and_keeps_the_inline_results(tmp_path):
    worker, seen = _same(tmp_path, latency=LinkImpairment(delay=0.033), late_from=0.6)
    assert worker.rewinds == 1 and any(s[3] == Refusal.STALE for s in seen)



def _report(queue) -> None:
    queue.put(can_start())


def test_a_daemonic_process_keeps_the_camera_inline():
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    worker = context.Process(target=_report, args=(queue,), daemon=True)  # a multiprocessing.Pool worker is
    worker.start()
    try:
        assert queue.get(timeout=120) is False and can_start()
    finally:
        worker.join()


def _in_pool(_: int) -> bool:
    return in_pool_worker()


def test_the_study_pools_workers_know_they_are_one_though_not_daemonic():
    outcomes = sorted(pool_outcomes(_in_pool, [0, 1], processes=2))
    assert [(i, result, error) for i, result, error in outcomes] == [(0, True, None), (1, True, None)]
    assert not in_pool_worker()


def test_the_camera_child_yields_its_core_outright_only_beside_a_step_thread():
    scenario = load_scenario("target-reaching-camera")
    tracker = MarkerTracker(endoscope_model(scenario.endoscope), TrackerLimits())
    for idle, policy in ((True, os.SCHED_IDLE), (False, os.SCHED_OTHER)):
        worker = CameraWorker(scenario, 1, tracker, scenario.period, idle=idle)  # returns once the child is ready
        try:
            assert os.sched_getscheduler(worker._process.pid) == policy
        finally:
            worker.close()
