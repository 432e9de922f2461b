"""The spine end to end: lock-step runs over real TCP and CAN, with numbers from the ground truth."""
import numpy as np
import pytest

from controller.safety import SupervisorState
from harness.recording import read_messages
from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world, run_scenario
from harness.scenarios import load_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("target-reaching")


def test_target_reaching_reaches_all_four_entry_points(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("reach")
    result = run_scenario(scenario, seed=1, out_dir=out)
    assert result.completed, result.entry_points
    for entry in result.entry_points:
        assert entry.success and entry.lateral_error_mm < 2.0 and entry.depth_mm > 1.5
        assert entry.reach_time_s is not None and 0.3 < entry.reach_time_s < entry.trial_time_s
    assert [e.distance_mm for e in result.entry_points] == pytest.approx([15, 30, 45, 60])
    topics = {topic for topic, _, _ in read_messages(out / "run.mcap")}
    assert {"/psm1/tool_world_truth", "/psm1/measured_js", "/psm1/setpoint_js", "/master_right/state", "/events"} <= topics


def test_same_seed_same_commands_bit_for_bit(scenario, tmp_path):
    short = scenario.model_copy(update={"time_limit": 1.2})
    first = run_scenario(short, seed=7, out_dir=tmp_path / "a")
    second = run_scenario(short, seed=7, out_dir=tmp_path / "b")
    other = run_scenario(short, seed=8, out_dir=tmp_path / "c")
    assert first.commands == second.commands > 2000
    assert first.command_digest == second.command_digest
    assert (tmp_path / "a" / "run.mcap").read_bytes() == (tmp_path / "b" / "run.mcap").read_bytes()
    assert other.command_digest != first.command_digest


class _Bench:
    """A rig with PSM1 at the scenario's start pose and a still, present hand on both masters."""

    def __init__(self, scenario, seed=3):
        self.scenario = scenario
        start = _to_world(scenario, scenario.task.start)
        joints = _start_joints(scenario, start)
        self.rig = build_rig(scenario, seed, joints)
        self.turned = aligned_hands(self.rig, joints)  # aligned with the tools, so teleoperation engages
        self.hand = {1: np.zeros(3), 2: np.zeros(3)}

    def run(self, seconds, move=None):
        rig = self.rig
        for _ in range(round(seconds / self.scenario.period)):
            now = rig.clock.advance(self.scenario.period)
            if move is not None:
                self.hand[1] = self.hand[1] + move * self.scenario.period
            rig.tick(now, self.scenario.period,
                     {arm: hand_state(p, np.zeros(3), rotation=self.turned[arm]) for arm, p in self.hand.items()})

    def close(self):
        self.rig.close()


def test_master_moves_the_tool_by_the_scaled_increment(scenario):
    bench = _Bench(scenario)
    try:
        bench.run(0.3)
        before = bench.rig.T_world_tip(1)[:3, 3].copy()
        velocity = np.array([0.0, 0.02, 0.0])  # hand to the right, 20 mm/s for 0.5 s
        bench.run(0.5, move=velocity)
        bench.run(0.3)
        moved = bench.rig.T_world_tip(1)[:3, 3] - before
        expected = bench.scenario.controller.scale * 0.01 * bench.scenario.scene.T_world_camera[:3, 0]
        np.testing.assert_allclose(moved, expected, atol=2e-4)  # camera x is the display's right
    finally:
        bench.close()


def test_silent_master_holds_the_arm_still(scenario):
    bench = _Bench(scenario)
    try:
        bench.run(0.3)
        server = bench.rig.servers[1]
        server.stop_stream = True
        bench.run(0.2, move=np.array([0.05, 0.0, 0.0]))
        link = bench.rig.controller.links[1]
        assert link.supervisor.state is SupervisorState.HOLD
        hold = [e for e in link.supervisor.events if e.state is SupervisorState.HOLD][-1]
        # the last frame left the device at stop time and needs the link's 50 ms to arrive
        assert hold.time - 0.300 == pytest.approx(0.050 + 0.030, abs=0.0025)
        q_hold = bench.rig.emulated_psms[1].true_joint_positions().copy()
        bench.run(0.2, move=np.array([0.05, 0.0, 0.0]))
        assert np.abs(bench.rig.emulated_psms[1].true_joint_positions() - q_hold).max() < 1e-5
        assert bench.rig.emulated_psms[1].state == "ENABLED"  # setpoints kept flowing
    finally:
        bench.close()


def test_lost_heartbeat_faults_and_stops_all_motion(scenario):
    bench = _Bench(scenario)
    try:
        bench.run(0.3)
        bench.rig.emulated_psms[1].faults.stop_heartbeat = True
        bench.run(0.3, move=np.array([0.0, 0.05, 0.0]))
        link = bench.rig.controller.links[1]
        assert link.supervisor.state is SupervisorState.FAULT
        fault = [e for e in link.supervisor.events if e.state is SupervisorState.FAULT][0]
        assert fault.time - 0.300 == pytest.approx(0.100, abs=0.011)  # 100 ms timeout, 10 ms heartbeat
        last_setpoint = bench.rig.psm_clients[1].setpoint_js().timestamp
        assert last_setpoint <= fault.time
        bench.rig.emulated_psms[1].faults.stop_heartbeat = False
        bench.run(0.3)
        assert link.supervisor.state is SupervisorState.FAULT  # never clears by itself
        assert bench.rig.psm_clients[1].setpoint_js().timestamp == last_setpoint
        assert bench.rig.controller.links[2].supervisor.state is SupervisorState.ENABLED
    finally:
        bench.close()


def test_recogniser_samples_every_device_at_20_hz(scenario):
    import torch

    from controller.recognition.model import SurgemeTransformer
    from controller.recognition.online import OnlineSurgemeClassifier

    torch.manual_seed(0)
    bench = _Bench(scenario)
    try:
        recogniser = OnlineSurgemeClassifier(SurgemeTransformer())
        bench.rig.controller.recogniser = recogniser
        bench.run(3.5, move=np.array([0.0, 0.01, 0.0]))
        # sampling starts once both arms are enabled and both masters have spoken (~0.05 s)
        assert 66 <= recogniser.samples <= 70
        assert recogniser.last_probabilities is not None  # a full 3 s window was classified
        assert recogniser.last_probabilities.sum() == pytest.approx(1.0, abs=1e-5)
        assert not recogniser.rejects
        psm1 = bench.rig.controller.recognition.tool_motion[1]  # (left, right): PSM1 is the right
        # the right hand moves at 10 mm/s: the tool at 3 mm/s along the display's right
        expected = bench.scenario.controller.scale * 0.01 * bench.scenario.scene.T_world_camera[:3, 0]
        R_world_psm1 = bench.scenario.scene.T_world_psm(1)[:3, :3]
        np.testing.assert_allclose(R_world_psm1 @ psm1.linear_velocity, expected, atol=3e-4)
    finally:
        bench.close()


def test_camera_in_the_loop_feeds_the_beta_confidence(tmp_path):
    camera_scenario = load_scenario("target-reaching-camera").model_copy(update={"time_limit": 2.0})
    run_scenario(camera_scenario, seed=1, out_dir=tmp_path, controller="ciac")
    messages = read_messages(tmp_path / "run.mcap")
    truth = [p for topic, _, p in messages if topic == "/endoscope/truth"]
    seen = [p for topic, _, p in messages if topic == "/vision/psm1"]
    ciac = [p for topic, _, p in messages if topic == "/ciac/psm1"]
    assert len(truth) == 61  # frames at k / 30 s for k = 0..60 within 2 s
    assert all(p["board_hidden"] == 0.0 and p["keydot_hidden"] == 0.0 for p in truth)
    assert sum(p["board_seen"] and p["keydot_seen"] for p in seen) >= 0.95 * len(seen)
    # a full window of seen frames: the Beta confidence sits at lam_max
    assert ciac[-1]["lambda"] == pytest.approx(0.8)
