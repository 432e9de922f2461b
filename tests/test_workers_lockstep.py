"""The workers in lock-step: marker tracking and the recogniser's forward pass in a thread give
the same results, tick for tick, and the same command digest as inline; a declared latency
delivers each result that much later; the rig joins the threads when the run ends; at wall
clock a busy worker drops and misses."""
from __future__ import annotations

import threading

import numpy as np
import pytest

from controller.workers import INLINE, LOCKSTEP, Processing, Worker
from harness.reaching.runner import run_scenario
from harness.scenarios import load_scenario
from harness.suture.runner import run_suture
from test_bench_sections import MODEL
from test_suture_run import QUICK, _scenario


class Workers:
    """A TickHook: before the first tick, the controller's workers become `vision` / `recognition`
    (the rig builds them `LOCKSTEP`); after every tick, each new vision result as (tick, capture
    time, sequence, board_seen, keydot_seen), and the workers' threads alive during the run."""

    def __init__(self, vision: Processing | None = None, recognition: Processing | None = None) -> None:
        self.vision, self.recognition = vision, recognition
        self.controller = None
        self.seen: list[tuple] = []
        self.running: set[str] = set()
        self._latest = None

    def before_tick(self, now, rig, hands) -> None:
        if self.controller is None:
            self.controller = c = rig.controller
            if self.vision is not None:
                c.vision_processing, c.camera = self.vision, c.camera
            if self.recognition is not None:
                c.recognition_processing, c.recogniser = self.recognition, c.recogniser

    def after_tick(self, now, rig) -> None:
        camera = rig.controller.camera
        if camera is not None and camera.latest is not self._latest:
            self._latest = r = camera.latest
            self.seen.append((now, r.timestamp, r.sequence, r.board_seen, r.keydot_seen))
        self.running.update(_worker_threads())

    def threads(self) -> list[str]:
        """The workers' threads that ran during the run, once it has ended: none may be left."""
        assert _worker_threads() == [], "the rig's close joins the workers' threads"
        return sorted(self.running)


def _worker_threads() -> list[str]:
    return sorted(t.name for t in threading.enumerate() if t.name.startswith(("vision", "recognition")))


def _camera_run(tmp_path, name: str, vision: Processing) -> tuple:
    scenario = load_scenario("target-reaching-camera").model_copy(update={"time_limit": 2.0})
    hook = Workers(vision=vision)
    result = run_scenario(scenario, seed=1, out_dir=tmp_path / name, controller="ciac", hooks=[hook],
                          record_images=0.0)
    return result, hook.seen, hook.controller.vision.counters, hook.threads()


def test_vision_in_a_thread_equals_inline_frame_for_frame_and_digest(tmp_path):
    inline, seen_inline, counted_inline, _ = _camera_run(tmp_path, "inline", INLINE)
    threaded, seen_threaded, counted, threads = _camera_run(tmp_path, "thread", LOCKSTEP)
    assert threads == ["vision"]  # the thread really ran the tracker
    assert len(seen_inline) >= 55 and sum(s[3] and s[4] for s in seen_inline) >= 50  # markers in view
    assert [s[1:] for s in seen_threaded] == [s[1:] for s in seen_inline]  # capture time, sequence, seen flags
    assert [s[0] for s in seen_threaded] == [s[0] for s in seen_inline]  # on the same ticks
    assert threaded.command_digest == inline.command_digest and threaded.commands == inline.commands > 0
    assert (counted.received, counted.processed, counted.dropped) == (len(seen_inline), len(seen_inline), 0)
    assert counted.latency == counted_inline.latency
    assert min(counted.latency) > 0.0  # capture to the tick: the link's 33 ms (and rounding)


def test_a_declared_latency_delivers_each_result_that_much_later_thread_or_inline(tmp_path):
    _, on_time, _, _ = _camera_run(tmp_path, "zero", LOCKSTEP)
    late = Processing(threaded=True, latency=0.010)
    threaded, seen_threaded, counted, _ = _camera_run(tmp_path, "late-thread", late)
    inline, seen_inline, _, _ = _camera_run(tmp_path, "late-inline", Processing(threaded=False, latency=0.010))
    assert seen_threaded == seen_inline and threaded.command_digest == inline.command_digest
    k = len(seen_threaded)
    assert [s[1:] for s in seen_threaded] == [s[1:] for s in on_time[:k]] and k >= len(on_time) - 1
    np.testing.assert_allclose([s[0] for s in seen_threaded], [s[0] + 0.010 for s in on_time[:k]], atol=1e-9)
    assert min(counted.latency) >= 0.010


def test_the_recogniser_in_a_thread_emits_what_inline_does_on_a_short_suture(tmp_path):
    path = MODEL  # the bundled expert model: it emits within a few seconds of a suture
    runs = {}
    for name, processing in (("inline", INLINE), ("thread", LOCKSTEP)):
        hook = Workers(recognition=processing)
        runs[name] = run_suture(_scenario(time_limit=6.0), seed=3, controller="ciac", skill=QUICK, throws=1,
                                model=path, hooks=[hook], out_dir=tmp_path / name, record_images=0.0)
        runs[name + "-threads"] = hook.threads()
        runs[name + "-counters"] = hook.controller.recognition.counters
        runs[name + "-probabilities"] = hook.controller.recogniser.last_probabilities
    inline, threaded = runs["inline"], runs["thread"]
    assert runs["thread-threads"] == ["recognition"] and runs["inline-threads"] == []
    predicted = threaded.timeline["predicted"]
    assert (predicted[:55] == -1).all() and (predicted[-20:] >= 0).all()  # emits once its 3 s window and EMA fill
    np.testing.assert_array_equal(predicted, inline.timeline["predicted"])
    np.testing.assert_array_equal(runs["thread-probabilities"], runs["inline-probabilities"])
    assert threaded.command_digest == inline.command_digest
    counted = runs["thread-counters"]
    assert counted.steps == runs["inline-counters"].steps >= 40 and counted.missed == 0


def test_at_wall_clock_a_busy_worker_is_never_waited_for_and_drops_the_older_frame():
    started, release = threading.Event(), threading.Event()
    done = []

    def slow(job: int) -> int:
        started.set()
        release.wait(10.0)
        done.append(job)
        return job * 10

    worker: Worker[int, int] = Worker(slow, "test", Processing(threaded=True, deterministic=False))
    try:
        worker.submit(1, 0.001)
        assert not started.wait(0.05)  # at wall clock a job starts at the tick's end
        worker.dispatch()
        assert started.wait(10.0)
        worker.submit(2, 0.002)
        worker.dispatch()
        assert worker.take(5.0) == [] and worker.busy()  # job 1 not done: the tick goes on, never waits
        assert worker.drop_queued() == 1 and worker.pending == 1  # job 2 never started: dropped
        worker.submit(3, 0.003)
        worker.dispatch()
        release.set()
        while worker.pending:
            worker.take(5.0) or started.wait(0.001)
        assert done == [1, 3]
    finally:
        worker.close()


def test_in_lock_step_a_result_waits_for_its_time_and_the_tick_waits_for_the_thread():
    gate = threading.Event()
    worker: Worker[int, int] = Worker(lambda job: gate.wait(10.0) and job + 1, "test", Processing(
        threaded=True, latency=0.005))
    try:
        worker.submit(1, 0.010)
        assert worker.take(0.014) == []  # due at 0.015
        threading.Timer(0.05, gate.set).start()
        assert worker.take(0.015) == [(1, 2)]  # waited for the thread
    finally:
        worker.close()


def test_a_jobs_exception_reaches_the_tick_that_takes_its_result():
    def broken(job: int) -> int:
        raise ValueError(f"bad frame {job}")

    for processing in (INLINE, LOCKSTEP):
        worker: Worker[int, int] = Worker(broken, "test", processing)
        worker.submit(7, 0.0)
        with pytest.raises(ValueError, match="bad frame 7"):
            worker.take(0.0)
        worker.close()


def test_at_wall_clock_a_window_that_comes_while_the_forward_pass_runs_is_a_missed_step():
    from controller.recognition.model import load_model
    from controller.recognition.online import OnlineSurgemeClassifier
    from controller.recognition_worker import RecognitionWorker
    from harness.lockstep.rig import hand_state

    recogniser = OnlineSurgemeClassifier(load_model(MODEL))
    forward, started, release = recogniser.classify, threading.Event(), threading.Event()

    def gated(window):  # the real forward pass, held until the test lets it finish
        started.set()
        release.wait(10.0)
        return forward(window)

    recogniser.classify = gated
    worker = RecognitionWorker(recogniser, Processing(threaded=True, deterministic=False))
    rng = np.random.default_rng(4)
    joints = (0.1, -0.2, 0.12, 0.3, 0.1, -0.1, 0.4)  # a tool pose, still

    def sample(k: int) -> None:  # 20 Hz samples: the window fills at the 60th (k = 59)
        hands = [hand_state(np.zeros(3), rng.normal(0.0, 0.05, 3)) for _ in range(2)]
        worker.sample(k * recogniser.period, *hands, joints, joints)
        worker.dispatch()  # the tick's last step

    def settle() -> None:  # the worker's job done and its result taken
        while worker._worker.pending:
            worker.poll(10.0)
            started.wait(0.001)

    try:
        for k in range(recogniser.window - 1):
            sample(k)
            settle()  # each sample its own job: the worker is idle when the next comes
        sample(recogniser.window - 1)
        assert started.wait(10.0)  # the first window is in the forward pass
        sample(recogniser.window)
        sample(recogniser.window + 1)
        # the two samples that came meanwhile wait on the tick's side, not yet in the window
        assert (worker.counters.steps, worker.counters.missed) == (1, 0)
        assert recogniser.last_probabilities is None and recogniser.samples == recogniser.window
        release.set()
        settle()
        first = recogniser.last_probabilities
        np.testing.assert_allclose(first.sum(), 1.0, rtol=1e-6)
        sample(recogniser.window + 2)  # goes with the two waiting: all enter, the newest is classified
        settle()
        assert (worker.counters.steps, worker.counters.missed) == (4, 2)
        assert recogniser.samples == recogniser.window + 3
        assert recogniser.last_probabilities is not first
        np.testing.assert_allclose(worker.tool_motion[0].linear_velocity, 0.0, atol=1e-12)  # the tool is still
    finally:
        release.set()
        worker.close()
