"""The compiled non-blocking socket calls and what `read_available` and `SendQueue` make of them, on real socket pairs."""
import socket

import pytest

from firmware_io._socket_io import queued, recv_now, send_now
from firmware_io.socket_io import SendQueue, read_available


@pytest.fixture
def pair():
    a, b = socket.socketpair()
    yield a, b
    a.close()
    b.close()


def test_recv_now_says_nothing_queued_data_and_close_apart(pair):
    a, b = pair  # blocking sockets: MSG_DONTWAIT must still never wait
    assert recv_now(a.fileno(), 100) is None
    b.sendall(b"abc")
    assert recv_now(a.fileno(), 100) == b"abc"
    b.sendall(b"0123456789")
    assert recv_now(a.fileno(), 4) == b"0123" and recv_now(a.fileno(), 100) == b"456789"
    b.close()
    assert recv_now(a.fileno(), 100) == b""


def test_queued_counts_what_waits_unread(pair):
    a, b = pair
    assert queued(a.fileno()) == 0
    b.sendall(b"12345")
    assert queued(a.fileno()) == 5
    recv_now(a.fileno(), 2)
    assert queued(a.fileno()) == 3
    with pytest.raises(OSError):
        queued(-1)


def test_bad_descriptors_and_sizes_raise(pair):
    with pytest.raises(OSError):
        recv_now(-1, 10)
    with pytest.raises(OSError):
        send_now(-1, b"x")
    with pytest.raises(ValueError):
        recv_now(pair[0].fileno(), 0)


def test_send_now_takes_what_the_kernel_takes_then_zero(pair):
    a, b = pair
    block = b"x" * 65536
    total = 0
    for _ in range(1000):
        sent = send_now(a.fileno(), block)
        if sent == 0:
            break
        total += sent
    assert sent == 0 and total > 0  # the peer reads nothing: the buffer fills, and the call never waits
    b.close()
    with pytest.raises(OSError):  # EPIPE or ECONNRESET, never SIGPIPE
        for _ in range(3):
            send_now(a.fileno(), b"y")


def test_read_available_and_send_queue_keep_frames_whole(pair):
    a, b = pair
    b.setblocking(False)
    queue = SendQueue(a, limit=300_000)
    frames = [bytes([i]) * 1000 for i in range(200)]  # 200 kB: more than the kernel takes at once
    assert all(queue.send(f) for f in frames)
    received, alive = b"", True
    while len(received) < 200_000:
        data, alive = read_available(b)
        received += data
        queue.flush()
    assert alive and received == b"".join(frames) and queue.bytes_sent == 200_000 and len(queue) == 0
    a.close()
    assert read_available(b) == (b"", False)
    assert not SendQueue(a).send(b"z")  # a closed socket: the link is down, nothing raised
