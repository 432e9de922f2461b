"""The lock-step bus behaves like python-can's virtual bus where the harness relies on it."""
from __future__ import annotations

import itertools
import threading

import can
import pytest

_ids = itertools.count()


def _frames() -> list[can.Message]:
    return [
        can.Message(arbitration_id=0x110, data=bytes(range(32)), is_fd=True, bitrate_switch=True, is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDE, data=b"\x01\x02", is_extended_id=True),
        can.Message(is_error_frame=True, arbitration_id=0x20000004, data=b"\x00" * 8),
        can.Message(arbitration_id=0x120, is_remote_frame=True, dlc=4, is_extended_id=False),
    ]


def _traffic(interface: str) -> dict[str, list[tuple]]:
    """Three nodes, one of them hearing its own frames; who received what, field by field."""
    channel = f"cmp-{interface}-{next(_ids)}"
    kwargs = {"interface": interface, "channel": channel, "fd": True}
    if interface == "virtual":
        kwargs["preserve_timestamps"] = True
    a, b = can.Bus(**kwargs), can.Bus(**kwargs)
    c = can.Bus(receive_own_messages=True, **kwargs)
    try:
        for sender, frame in zip((a, b, c, a), _frames(), strict=True):
            sender.send(frame)
        received = {}
        for name, bus in (("a", a), ("b", b), ("c", c)):
            got = []
            while (msg := bus.recv(timeout=0)) is not None:
                got.append((msg.arbitration_id, bytes(msg.data), msg.dlc, msg.is_fd, msg.bitrate_switch,
                            msg.is_extended_id, msg.is_error_frame, msg.is_remote_frame, msg.is_rx))
            received[name] = got
        return received
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_same_deliveries_as_the_virtual_bus():
    ours, reference = _traffic("ciac-lockstep"), _traffic("virtual")
    assert ours == reference
    assert [len(ours[n]) for n in "abc"] == [2, 3, 4]  # c hears its own frame as well


def test_a_sender_keeps_its_message_unchanged_and_receivers_get_their_own():
    a = can.Bus(interface="ciac-lockstep", channel="own-copies")
    b = can.Bus(interface="ciac-lockstep", channel="own-copies")
    c = can.Bus(interface="ciac-lockstep", channel="own-copies")
    try:
        frame = can.Message(arbitration_id=1, data=b"\x05", is_extended_id=False)
        a.send(frame)
        got_b, got_c = b.recv(0), c.recv(0)
        got_b.data[0] = 99
        assert frame.data[0] == 5 and got_c.data[0] == 5 and got_b is not got_c
        assert got_b.is_rx and got_c.is_rx
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_a_blocking_recv_wakes_when_another_thread_sends():
    a = can.Bus(interface="ciac-lockstep", channel="blocking")
    b = can.Bus(interface="ciac-lockstep", channel="blocking")
    try:
        timer = threading.Timer(0.02, lambda: a.send(can.Message(arbitration_id=7, data=b"\x01", is_extended_id=False)))
        timer.start()
        msg = b.recv(timeout=5.0)
        timer.join()
        assert msg is not None and msg.arbitration_id == 7
        assert b.recv(timeout=0.01) is None
    finally:
        a.shutdown()
        b.shutdown()


def test_a_closed_bus_refuses_to_send_and_leaves_the_channel():
    a = can.Bus(interface="ciac-lockstep", channel="closing")
    b = can.Bus(interface="ciac-lockstep", channel="closing")
    b.shutdown()
    a.send(can.Message(arbitration_id=3, data=b"", is_extended_id=False))  # nobody listening: fine
    a.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(can.Message(arbitration_id=3, data=b"", is_extended_id=False))
