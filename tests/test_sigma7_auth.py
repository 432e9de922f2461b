"""Authenticated sigma.7 link: key loading, handshake, and 10,000 forged or replayed frames refused.

The attackers here are real TCP peers on loopback that replay recorded sessions or sign
with a wrong key, against the unchanged Sigma7Client and EmulatedSigma7Server.
Attack budget: 3,000 (cross-session replay) + 3,000 (wrong key) + 3,000 (tampered and
in-session replays) + 1,000 (replayed controller session) = 10,000 frames, 0 accepted.
"""
from __future__ import annotations

import os
import socket
import time
import zlib
from typing import Callable

import numpy as np
import pytest
from sigma7_samples import random_state

from firmware_io.clock import SimulatedClock
from firmware_io.sigma7 import FrameType, Sigma7Client, StreamDecoder, encode_frame, state_payload
from firmware_io.sigma7_auth import (
    HELLO_SIZE,
    decode_hello,
    encode_hello,
    load_key,
    new_nonce,
    session_keys,
)
from harness.emulators.latency import LinkImpairment
from harness.emulators.sigma7 import EmulatedSigma7Server, settle

PSK = bytes(range(32))
WRONG_PSK = bytes(range(1, 33))


def _drain(sock: socket.socket, into: bytearray) -> None:
    sock.setblocking(False)
    try:
        while chunk := sock.recv(65536):
            into += chunk
    except BlockingIOError:
        pass


def _poll_until(client: Sigma7Client, total: int) -> None:
    deadline = time.monotonic() + 5.0  # a safety net only; nothing is asserted on time
    while client.bytes_received < total and client.connected and time.monotonic() < deadline:
        client.poll()


def _state_frames(keys_state: bytes | None, n: int, first_seq: int = 1) -> list[bytes]:
    rng = np.random.default_rng(first_seq)
    return [encode_frame(FrameType.STATE, seq, seq * 1e-3, state_payload(random_state(rng)), keys_state)
            for seq in range(first_seq, first_seq + n)]


def _fake_device(make_stream: Callable[[bytes], bytes]) -> Sigma7Client:
    """A device that reads the controller's HELLO and answers with `make_stream(client_nonce)`."""
    with socket.create_server(("127.0.0.1", 0)) as listener:
        client = Sigma7Client(*listener.getsockname()[:2], SimulatedClock(), key=PSK)
        client.connect()
        conn, _ = listener.accept()
        with conn:
            stream = make_stream(decode_hello(conn.recv(HELLO_SIZE, socket.MSG_WAITALL)))
            conn.setblocking(False)
            sent = 0
            while sent < len(stream):  # one thread: write what the kernel takes, let the client read
                try:
                    sent += conn.send(stream[sent:sent + 65536])
                except BlockingIOError:
                    pass
                client.poll()
            _poll_until(client, len(stream))
    return client


def _record_device_session(n: int) -> bytes:
    """Everything a genuine emulator sends in one authenticated session of n states."""
    server = EmulatedSigma7Server(LinkImpairment(delay=0.0), key=PSK)
    recorder = socket.create_connection(server.start())
    recorder.sendall(encode_hello(new_nonce()))
    server.accept()
    received, rng = bytearray(), np.random.default_rng(0)
    for step in range(n):
        server.publish(step * 1e-3, random_state(rng))
        server.pump(step * 1e-3)
        _drain(recorder, received)
    while len(received) < server.bytes_sent:
        _drain(recorder, received)
    recorder.close()
    server.close()
    return bytes(received)


def test_states_replayed_from_another_session_are_all_refused():
    recorded = _record_device_session(3000)
    assert decode_hello(recorded[:HELLO_SIZE]) is not None and len(recorded) == HELLO_SIZE + 3000 * 218
    client = _fake_device(lambda client_nonce: recorded)
    assert client.authenticated and client.bytes_received == len(recorded)
    assert client.decoder.accepted == 0 and client.latest is None
    assert client.decoder.rejected == {"bad_tag": 3000}


def test_states_signed_without_the_key_are_all_refused():
    def forger(client_nonce: bytes) -> bytes:
        nonce = new_nonce()
        keys = session_keys(WRONG_PSK, nonce, client_nonce)
        return encode_hello(nonce) + b"".join(_state_frames(keys.state, 3000))
    client = _fake_device(forger)
    assert client.decoder.accepted == 0 and client.decoder.rejected == {"bad_tag": 3000}


def test_tampered_and_in_session_replayed_frames_are_refused_genuine_ones_kept():
    def device(client_nonce: bytes) -> bytes:
        nonce = new_nonce()
        genuine = _state_frames(session_keys(PSK, nonce, client_nonce).state, 1000)
        stream = [encode_hello(nonce)]
        for i, frame in enumerate(genuine):
            tampered = bytearray(frame[:-4])
            tampered[18 + i % 164] ^= 0x40  # one payload bit, CRC recomputed: only the tag can tell
            tampered += zlib.crc32(tampered).to_bytes(4, "little")
            stream += [frame, bytes(tampered), frame if i % 2 else genuine[max(0, i - 5)]]
        return b"".join(stream)
    client = _fake_device(device)
    decoder = client.decoder
    assert decoder.accepted == 1000 and client.latest.sequence == 1000
    assert decoder.rejected["bad_tag"] == 1000
    assert decoder.rejected["duplicate_sequence"] + decoder.rejected["old_sequence"] == 1000
    assert sum(decoder.rejected.values()) == 2000


def test_force_frames_replayed_from_another_session_are_all_refused():
    recorded = bytearray()
    with socket.create_server(("127.0.0.1", 0)) as listener:  # record a controller session
        client = Sigma7Client(*listener.getsockname()[:2], SimulatedClock(), key=PSK)
        client.connect()
        conn, _ = listener.accept()
        recorded += conn.recv(HELLO_SIZE, socket.MSG_WAITALL)
        conn.sendall(encode_hello(new_nonce()))
        _poll_until(client, HELLO_SIZE)
        for i in range(1000):
            assert client.send_force(np.full(3, i * 0.01), np.zeros(3), 0.0)
            _drain(conn, recorded)
        while len(recorded) < client.bytes_sent:
            _drain(conn, recorded)
        client.close()
        conn.close()
    server = EmulatedSigma7Server(LinkImpairment(delay=0.0), key=PSK)
    attacker = socket.create_connection(server.start())
    attacker.sendall(bytes(recorded))
    server.accept()
    deadline = time.monotonic() + 5.0
    while server.bytes_received < len(recorded) and time.monotonic() < deadline:
        server.pump(0.0)
    assert server.bytes_received == len(recorded) == HELLO_SIZE + 1000 * 110
    assert server.force_decoder.accepted == 0 and server.latest_force is None
    assert server.force_decoder.rejected == {"bad_tag": 1000}
    attacker.close()
    server.close()


def test_unkeyed_peers_are_refused_on_both_sides():
    keyed = EmulatedSigma7Server(key=PSK)
    plain_client = Sigma7Client(*keyed.start(), SimulatedClock())
    plain_client.connect()
    with pytest.raises(ConnectionError, match="authenticated"):
        keyed.accept(timeout=0.05)
    keyed.close()
    plain = EmulatedSigma7Server(LinkImpairment(delay=0.0))
    keyed_client = Sigma7Client(*plain.start(), SimulatedClock(), key=PSK)
    keyed_client.connect()
    plain.accept()
    plain.publish(0.0, random_state(np.random.default_rng(1)))
    plain.pump(0.0)
    settle(keyed_client, plain)
    assert keyed_client.poll() is None and not keyed_client.connected
    assert keyed_client.decoder.rejected == {"bad_hello": 1} and keyed_client.decoder.accepted == 0
    assert keyed_client.send_force(np.zeros(3), np.zeros(3), 0.0) is False
    plain_client.close()
    keyed_client.close()
    plain.close()


def test_plain_decoder_refuses_authenticated_frames_and_keyed_decoder_plain_ones():
    keyed = _state_frames(b"s" * 32, 5)
    plain = _state_frames(None, 5, first_seq=6)
    assert StreamDecoder().feed(b"".join(keyed)) == []
    decoder = StreamDecoder(key=b"s" * 32)
    assert [s.sequence for s in decoder.feed(b"".join(keyed + plain))] == [1, 2, 3, 4, 5]
    assert decoder.rejected == {"bad_type": 5}


def test_non_loopback_listen_needs_a_key():
    with pytest.raises(ValueError, match="without a key"):
        EmulatedSigma7Server(host="192.0.2.10")
    EmulatedSigma7Server(host="192.0.2.10", key=PSK)  # allowed (not started: tests stay on loopback)


def test_load_key_from_file_or_environment_only(tmp_path, monkeypatch):
    path = tmp_path / "sigma7.key"
    path.write_bytes(b"  " + b"x" * 40 + b"\n")
    path.chmod(0o600)
    assert load_key(path=path) == b"x" * 40
    monkeypatch.setenv("CIAC_SIGMA7_KEY", "y" * 32)
    assert load_key(env="CIAC_SIGMA7_KEY") == b"y" * 32
    with pytest.raises(ValueError, match="exactly one"):
        load_key()
    with pytest.raises(ValueError, match="exactly one"):
        load_key(path=path, env="CIAC_SIGMA7_KEY")
    with pytest.raises(ValueError, match="not set"):
        load_key(env="CIAC_SIGMA7_NO_SUCH_KEY")
    monkeypatch.setenv("CIAC_SIGMA7_KEY", "short")
    with pytest.raises(ValueError, match="at least 32"):
        load_key(env="CIAC_SIGMA7_KEY")
    path.chmod(0o640)
    with pytest.raises(ValueError, match="chmod 600"):
        load_key(path=path)
    assert os.stat(path).st_mode & 0o777 == 0o640


def test_session_keys_differ_per_nonce_and_direction():
    a, b = new_nonce(), new_nonce()
    keys = session_keys(PSK, a, b)
    assert keys.state != keys.force
    assert keys != session_keys(PSK, b, a) != session_keys(WRONG_PSK, a, b)
    assert keys == session_keys(PSK, a, b)
