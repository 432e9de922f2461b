"""The one episode loop (harness.lockstep.episode) with a task of the test's own: what the
loop promises every task, on the real rig."""
import numpy as np
import pytest

from harness.lockstep.episode import run_episode
from harness.lockstep.rig import aligned_hands, hand_state
from harness.lockstep.scenario_bench import TaskBench
from harness.lockstep.task import Episode
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import Scenario, load_scenario
from harness.task_kinds import TASK_KINDS

TICKS = 120


class StillHands:
    """A task whose hands rest where the tools are; the display shows the tick's own time."""

    def __init__(self, scenario):
        self.joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
        self.seen, self.recorded, self.ticks = [], [], 0

    @property
    def done(self):
        return self.ticks >= TICKS

    def start_joints(self):
        return self.joints

    def bench(self):
        return TaskBench()  # traditional teleoperation

    def reset(self, rig):
        rotations = aligned_hands(rig, self.joints)
        self.hands_now = {arm: hand_state(np.zeros(3), np.zeros(3), rotation=rotations[arm]) for arm in (1, 2)}
        return ()

    def describe(self):
        return "still hands"

    def hands(self, now, seen):
        self.seen.append((now, seen))
        return self.hands_now

    def after_tick(self, now, tick, rig):
        self.ticks = tick
        return now

    def record(self, now, tick, recorder, channels):
        self.recorded.append(tick)

    def result(self, episode: Episode):
        return episode


class CountingHook:
    def __init__(self):
        self.before, self.after = [], []

    def before_tick(self, now, rig, hands):
        self.before.append((now, sorted(hands)))

    def after_tick(self, now, rig):
        self.after.append(now)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("target-reaching")


def test_the_loop_ticks_until_done_shows_the_display_late_and_calls_the_hooks(scenario, tmp_path):
    task, hook = StillHands(scenario), CountingHook()
    episode = run_episode(scenario, task, seed=3, hooks=[hook], out_dir=tmp_path)
    assert episode.ticks == TICKS and episode.sim_time_s == pytest.approx(TICKS * scenario.period)
    assert [now for now, _ in hook.before] == hook.after == [now for now, _ in task.seen]
    assert all(arms == [1, 2] for _, arms in hook.before)
    # what the task put on the display after tick k reaches it 33 ms (33 ticks) later
    delay = round(scenario.links.display_delay / scenario.period)
    assert all(seen is None for _, seen in task.seen[:delay])
    lags = [round((now - seen) / scenario.period) for now, seen in task.seen[delay:]]
    assert lags == [delay] * (TICKS - delay)
    # the record rate: 50 Hz of 1 ms ticks is every 20th tick
    assert task.recorded == list(range(20, TICKS + 1, 20))
    assert len(episode.command_digest) == 64 and episode.recording == str(tmp_path / "run.mcap")


def test_every_task_kind_of_the_scenario_schema_has_a_plug_in():
    kinds = {member.model_fields["kind"].default for member in Scenario.model_fields["task"].annotation.__args__}
    assert kinds == set(TASK_KINDS) == {"target_reaching", "four_throw_suture"}


def test_every_plug_in_names_a_run_a_report_writer_and_a_table_that_exist():
    for kind in TASK_KINDS.values():
        for target in (kind.runner, kind.report, kind.table):
            module, name = target.split(":")
            assert callable(getattr(__import__(module, fromlist=[name]), name)), target
