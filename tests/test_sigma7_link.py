"""Sigma7Client against EmulatedSigma7Server over real loopback TCP, in lock-step simulated time."""
from __future__ import annotations

import contextlib
import dataclasses
import socket
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from sigma7_samples import random_state

from firmware_io.clock import MonotonicClock, SimulatedClock
from firmware_io.sigma7 import HapticDevice, Sigma7Client, encode_state
from harness.emulators.latency import LinkImpairment
from harness.emulators.sigma7 import (
    EmulatedSigma7Server,
    RealtimeSigma7Service,
    settle,
    settle_forces,
)

PERIOD = 0.001
KEY = b"k" * 32  # tests only; a real key comes from sigma7_auth.load_key
IMPAIRMENTS = {
    "paper_50ms": LinkImpairment(),
    "no_delay": LinkImpairment(delay=0.0),
    # TCP: jitter and reordering show as late bursts, a lost segment as a 200 ms retransmission
    "jitter_loss": LinkImpairment(delay=0.02, jitter=0.002, loss=0.002, reorder=0.05),
    "authenticated_50ms": LinkImpairment(),
}


class Link:
    """One client/server pair on a simulated clock, stepped like the runner steps it."""

    def __init__(self, impairment: LinkImpairment, seed: int = 0, key: bytes | None = None) -> None:
        self.clock = SimulatedClock()
        self.server = EmulatedSigma7Server(impairment, seed=seed, key=key)
        host, port = self.server.start()
        self.client = Sigma7Client(host, port, self.clock, key=key)
        self.client.connect()
        self.server.accept()
        settle(self.client, self.server)
        assert self.client.poll() is None  # takes the device's HELLO on an authenticated link
        assert self.client.authenticated == (key is not None)
        self.rng = np.random.default_rng(seed)

    def step(self, publish: bool = True):
        now = self.clock.now()
        sample = random_state(self.rng) if publish else None
        if sample is not None:
            self.server.publish(now, sample)
        self.server.pump(now)
        settle(self.client, self.server)
        polled = self.client.poll()
        self.clock.advance(PERIOD)
        return sample, polled

    def close(self) -> None:
        self.client.close()
        self.server.close()


@pytest.fixture(params=sorted(IMPAIRMENTS))
def link(request):
    pair = Link(IMPAIRMENTS[request.param], key=KEY if "authenticated" in request.param else None)
    yield pair
    pair.close()


@pytest.fixture
def paper_link():
    pair = Link(LinkImpairment())
    yield pair
    pair.close()


# --- contract: what the controller relies on, for every link configuration -------------

def test_client_is_a_haptic_device(link):
    assert isinstance(link.client, HapticDevice)
    assert link.client.latest is None and link.client.age() == float("inf") and link.client.stale()


def test_states_arrive_intact_in_order_and_newest_wins(link):
    sent, got = {}, []
    for _ in range(300):
        sample, polled = link.step()
        sent[link.server.published] = sample
        if polled is not None:
            got.append(polled)
    assert len(got) > 20  # bursts (head-of-line blocking) arrive together: only the newest is taken
    seqs = [s.sequence for s in got]
    assert seqs == sorted(set(seqs))
    for state in got:
        fields = sent[state.sequence]
        assert np.array_equal(state.rotation, fields.rotation) and state.buttons == fields.buttons
        assert state.timestamp == pytest.approx((state.sequence - 1) * PERIOD, abs=1e-12)
    assert link.client.bytes_received == link.server.bytes_sent


def test_force_frames_reach_the_device_in_order(link):
    for i in range(20):
        assert link.client.send_force(np.array([i, 0.0, 1.0]), np.zeros(3), 0.25 * i)
    settle_forces(link.client, link.server)
    link.server.pump(link.clock.now())
    assert [c.sequence for c in link.server.forces] == list(range(1, 21))
    assert link.server.latest_force.gripper_force == 4.75
    assert np.array_equal(link.server.latest_force.force, [19.0, 0.0, 1.0])
    assert link.server.bytes_received == link.client.bytes_sent
    assert link.server.force_decoder.accepted == 20 and not link.server.force_decoder.rejected


def test_non_finite_force_is_refused_before_anything_is_sent(link):
    before = link.client.bytes_sent  # the HELLO of an authenticated link
    with pytest.raises(ValueError, match="non-finite"):
        link.client.send_force(np.array([0.0, np.nan, 0.0]), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        link.client.send_force(np.zeros(3), np.zeros(3), float("inf"))
    assert link.client.bytes_sent == before and link.client.force_sequence == 0
    link.client.send_force(np.zeros(3), np.zeros(3), 0.0)
    settle_forces(link.client, link.server)
    link.server.pump(link.clock.now())
    assert [c.sequence for c in link.server.forces] == [1]


def test_peer_close_and_reset_never_raise_from_poll(link):
    for _ in range(60):
        link.step()
    link.server.disconnect(reset=True)
    for _ in range(3):
        assert link.step(publish=False)[1] is None
    assert not link.client.connected
    assert link.client.send_force(np.zeros(3), np.zeros(3), 0.0) is False


# --- timing against the simulated clock, the paper's 50 ms link --------------------------

def test_state_published_at_zero_arrives_at_50ms_and_goes_stale_after_the_watchdog(paper_link):
    arrivals = {}
    for step in range(51):
        _, polled = paper_link.step()
        if polled is not None:
            arrivals.setdefault(polled.sequence, round(step * PERIOD, 9))
    assert arrivals == {1: 0.050}
    assert paper_link.client.latest.timestamp == 0.0
    assert paper_link.client.age() == pytest.approx(PERIOD)  # the step advanced the clock
    paper_link.server.stop_stream = True
    for step in range(80):
        paper_link.step()
        if paper_link.client.stale():
            break
    # frames published up to the stop still arrive for 50 ms, then the 30 ms watchdog runs
    assert paper_link.client.latest.sequence == 51
    assert paper_link.client.received_at == pytest.approx(0.100)
    assert 0.030 < paper_link.client.age() <= 0.031 + 1e-12


def test_frozen_device_is_refused_as_duplicates_and_goes_stale(paper_link):
    for _ in range(60):
        paper_link.step()
    paper_link.server.freeze = True
    for _ in range(100):
        paper_link.step()
    decoder = paper_link.client.decoder
    # 50 of the 100 repeats are still on the 50 ms line; every one that arrived was refused
    assert decoder.rejected["duplicate_sequence"] == 50 and decoder.accepted == 60
    assert paper_link.client.stale()


def test_corrupted_frames_are_each_rejected_and_the_rest_accepted():
    pair = Link(LinkImpairment(delay=0.0), seed=3)
    pair.server.corrupt_rate = 0.3
    for _ in range(1000):
        pair.step()
    assert 200 < pair.server.corrupted < 400
    assert pair.client.decoder.accepted == 1000 - pair.server.corrupted
    pair.close()


def test_client_close_is_seen_by_the_server(paper_link):
    paper_link.step()
    paper_link.client.close()
    paper_link.server.pump(paper_link.clock.now())
    assert not paper_link.server.client_connected and paper_link.client.fileno() == -1
    assert paper_link.client.poll() is None


def test_lock_step_runs_are_identical_for_a_seed():
    def run(seed):
        pair = Link(IMPAIRMENTS["jitter_loss"], seed=seed)
        pair.server.corrupt_rate = 0.05
        trace = [(p.sequence, p.position.tobytes(), pair.client.received_at)
                 for _, p in (pair.step() for _ in range(500)) if p is not None]
        counts = dict(pair.client.decoder.rejected)
        pair.close()
        return trace, counts
    first, again, other = run(11), run(11), run(12)
    assert first == again and first != other
    # TCP never reorders: nothing is refused as old; every corrupted frame is caught
    assert "old_sequence" not in first[1] and sum(first[1].values()) > 0


def test_split_frames_over_tcp_are_reassembled():
    clock = SimulatedClock()
    with socket.create_server(("127.0.0.1", 0)) as listener:
        client = Sigma7Client(*listener.getsockname()[:2], clock)
        client.connect()
        conn, _ = listener.accept()
        frame = encode_state(random_state(np.random.default_rng(4), sequence=1))
        sent = 0
        for piece in (frame[:7], frame[7:100], frame[100:] + frame[:3]):
            conn.sendall(piece)
            sent += len(piece)
            while client.bytes_received < sent:
                client.poll()
        assert client.latest is not None and client.latest.sequence == 1
        assert client.decoder.buffered == 3
        conn.close()
        client.close()


def test_server_refuses_non_loopback_and_times_out_clearly():
    with pytest.raises(ValueError, match="loopback"):
        EmulatedSigma7Server(host="0.0.0.0")
    server = EmulatedSigma7Server()
    server.start()
    with pytest.raises(TimeoutError, match="no controller connected"):
        server.accept(timeout=0.01)
    server.close()


@contextlib.contextmanager
def stepped(service: RealtimeSigma7Service) -> Iterator[tuple[str, int]]:
    """The service started and ticked every millisecond of the monotonic clock from a
    thread, as emulate's loop steps it; stopped on the way out."""
    address, stop, clock = service.start(), threading.Event(), MonotonicClock()

    def loop() -> None:
        while not stop.wait(0.001):
            service.tick(clock.now())

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield address
    finally:
        stop.set()
        thread.join()
        service.stop()


def test_realtime_service_streams_a_state_each_tick():
    sample = random_state(np.random.default_rng(5))
    service = RealtimeSigma7Service(lambda now: sample, impairment=LinkImpairment(delay=0.0))
    with stepped(service) as (host, port):
        client = Sigma7Client(host, port, MonotonicClock())
        client.connect()
        deadline = time.monotonic() + 5.0  # a safety net only; nothing is asserted on time
        while client.decoder.accepted < 20 and time.monotonic() < deadline:
            client.poll()
            time.sleep(0.001)
        client.close()
    assert client.decoder.accepted >= 20 and not client.decoder.rejected
    assert np.array_equal(client.latest.position, sample.position)


def test_a_hand_past_the_devices_range_is_held_at_the_stop(paper_link):
    """A simulated hand at z = 1.2 m (a novice in a study drifted past 1 m) reaches the
    controller as the device would report it: at the 1 m stop, not moving along z."""
    sample = random_state(np.random.default_rng(3))
    past = dataclasses.replace(sample, position=np.array([0.1, -0.2, 1.2]), linear_velocity=np.array([0.1, 0.2, 0.3]))
    paper_link.server.publish(0.0, past)
    got = None
    for _ in range(80):  # the paper's 50 ms
        _, polled = paper_link.step(publish=False)
        got = polled or got
    assert got is not None and paper_link.server.held_at_stop == 1
    np.testing.assert_array_equal(got.position, [0.1, -0.2, 1.0])
    np.testing.assert_array_equal(got.linear_velocity, [0.1, 0.2, 0.0])
