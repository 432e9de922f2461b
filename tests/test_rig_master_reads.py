"""The lock-step rig's masters read their TCP link only when the controller wrote to it or closed it."""
import numpy as np
import pytest

import harness.emulators.sigma7 as sigma7_emulator
from harness.lockstep.rig import aligned_hands, build_rig, hand_state
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario


@pytest.fixture()
def rig(monkeypatch):
    scenario = load_scenario("target-reaching")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 3, joints)
    rig.turned = aligned_hands(rig, joints)
    rig.reads = 0
    real_read = sigma7_emulator.read_available

    def counted(sock):
        rig.reads += 1
        return real_read(sock)

    monkeypatch.setattr(sigma7_emulator, "read_available", counted)
    yield rig
    rig.close()


def _run(rig, ticks):
    for _ in range(ticks):
        now = rig.clock.advance(0.001)
        rig.tick(now, 0.001, {arm: hand_state(np.zeros(3), np.zeros(3), rotation=rig.turned[arm]) for arm in (1, 2)})


def test_no_read_while_the_controller_sends_nothing_and_a_force_it_sends_is_read_on_the_next_tick(rig):
    _run(rig, 200)
    assert rig.reads == 0
    client, server = rig.clients[1], rig.servers[1]
    assert client.send_force(np.array([0.5, -0.25, 1.0]), np.zeros(3), 0.0)
    _run(rig, 1)
    assert rig.reads == 1
    assert server.latest_force is not None and server.latest_force.force.tolist() == [0.5, -0.25, 1.0]
    assert server.bytes_received == client.bytes_sent
    _run(rig, 50)
    assert rig.reads == 1 and len(server.forces) == 1


def test_a_controller_that_closes_its_link_is_seen_gone_on_the_next_tick(rig):
    _run(rig, 20)
    rig.clients[2].close()
    _run(rig, 1)
    assert rig.reads == 1
    assert rig.servers[2].client_connected is False and rig.servers[1].client_connected is True
